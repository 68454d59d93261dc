//! CDR encoding with the 4-byte encapsulation header that rosbag2 and DDS put before a message.

use byteorder::LittleEndian;

/// Encapsulation header for little-endian plain CDR (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Encapsulation header for big-endian plain CDR (`CDR_BE`).
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Why a CDR buffer could not be decoded or a value encoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// The buffer is shorter than the encapsulation header.
    #[error("CDR buffer of {0} bytes has no 4-byte encapsulation header")]
    TooShort(usize),
    /// An encapsulation kind other than plain CDR (XCDR2, PL_CDR...).
    #[error("unsupported CDR encapsulation {0:02x?}")]
    Encapsulation([u8; 2]),
    /// The payload does not match the message type.
    #[error("CDR payload does not decode as {type_name}: {source}")]
    Payload {
        /// The type that was expected.
        type_name: &'static str,
        /// The decoder's error.
        source: cdr_encoding::Error,
    },
}

/// Encodes a message as little-endian CDR with its encapsulation header.
pub fn encode<T: serde::Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value).map_err(|source| CdrError::Payload {
        type_name: std::any::type_name::<T>(),
        source,
    })?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes a CDR message (little- or big-endian) that starts with its encapsulation header.
pub fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let payload = &bytes[4..];
    let map_err = |source| CdrError::Payload { type_name: std::any::type_name::<T>(), source };
    match [bytes[0], bytes[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(payload).map(|(v, _)| v).map_err(map_err),
        [0x00, 0x00] => {
            cdr_encoding::from_bytes::<T, byteorder::BigEndian>(payload).map(|(v, _)| v).map_err(map_err)
        }
        other => Err(CdrError::Encapsulation(other)),
    }
}
