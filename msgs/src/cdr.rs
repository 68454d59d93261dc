//! CDR encoding with the 4-byte encapsulation header that rosbag2 and DDS put before a message.
//!
//! ROS `string` fields are read strictly ([`ros_string`]): a missing NUL terminator or a NUL
//! inside the text is a decode error, never a silently shortened string.

use byteorder::LittleEndian;
use serde::de::Visitor as _;
use serde::Deserialize as _;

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
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value)
        .map_err(|source| CdrError::Payload { type_name: std::any::type_name::<T>(), source })?;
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
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(payload).map(|(v, _)| v).map_err(map_err),
        other => Err(CdrError::Encapsulation(other)),
    }
}

/// Why the bytes of a CDR `string` are not a ROS string.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RosStringError {
    /// The last counted byte is not NUL: the string was cut (or its length is wrong).
    #[error("CDR string of {len} bytes does not end with its NUL terminator")]
    MissingTerminator {
        /// Bytes counted by the length prefix.
        len: usize,
    },
    /// A NUL before the terminator: C and DDS peers would see a shorter string than we do.
    #[error("CDR string holds a NUL character at byte {index} before its terminator")]
    InteriorNul {
        /// Offset of the first NUL.
        index: usize,
    },
    /// The text is not UTF-8.
    #[error("CDR string is not UTF-8: {0}")]
    Utf8(#[from] std::str::Utf8Error),
}

/// Checks the counted bytes of a CDR `string` (the length prefix counts the terminator) and
/// returns the text without its terminator. Zero bytes is the empty string (some DDS vendors send
/// it so); otherwise the last byte must be NUL and no other byte may be.
pub fn ros_string_from_cdr(counted: &[u8]) -> Result<&str, RosStringError> {
    let Some((&last, text)) = counted.split_last() else {
        return Ok("");
    };
    if last != 0 {
        return Err(RosStringError::MissingTerminator { len: counted.len() });
    }
    if let Some(index) = text.iter().position(|&b| b == 0) {
        return Err(RosStringError::InteriorNul { index });
    }
    Ok(std::str::from_utf8(text)?)
}

/// Visitor of a CDR string read as its counted bytes (see [`ros_string_from_cdr`]).
struct CdrStringVisitor;

impl<'de> serde::de::Visitor<'de> for CdrStringVisitor {
    type Value = String;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a NUL-terminated CDR string")
    }

    fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<String, E> {
        ros_string_from_cdr(v).map(str::to_owned).map_err(E::custom)
    }

    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<String, E> {
        match v.find('\0') {
            Some(index) => Err(E::custom(RosStringError::InteriorNul { index })),
            None => Ok(v.to_owned()),
        }
    }
}

/// A ROS `string` read strictly; see [`ros_string`].
struct RosString(String);

impl<'de> serde::Deserialize<'de> for RosString {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        if d.is_human_readable() {
            // JSON/YAML (fixtures, parameters, CLI): a plain string, still without NUL.
            let s = String::deserialize(d)?;
            return CdrStringVisitor.visit_str(&s).map(RosString);
        }
        // CDR's string and sequence<octet> share a layout (aligned u32 length, bytes): reading
        // the bytes shows the terminator that the CDR string reader would drop unchecked.
        d.deserialize_bytes(CdrStringVisitor).map(RosString)
    }
}

/// `deserialize_with` for ROS `string` fields: in CDR (DDS, rosbag2) a string without its NUL
/// terminator or with a NUL inside is an error instead of being cut silently ("hell" for
/// "hello", "go to the sofa" for "go to the sofa\0..."); human-readable formats only refuse NUL.
pub fn ros_string<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    RosString::deserialize(d).map(|s| s.0)
}

/// `deserialize_with` for ROS `string[]` fields, each element read as [`ros_string`] reads one.
pub fn ros_strings<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    Vec::<RosString>::deserialize(d).map(|v| v.into_iter().map(|s| s.0).collect())
}
