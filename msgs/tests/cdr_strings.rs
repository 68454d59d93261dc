//! ROS strings are read strictly (issue 13): a CDR string whose last counted byte is not NUL,
//! or with a NUL inside, is a decode error on every path that decodes our message types (our
//! `decode`, and `cdr_encoding::from_bytes` as RustDDS/ros2-client call it for subscriptions).

use byteorder::LittleEndian;
use o3dsim_msgs::cdr::{ros_string_from_cdr, RosStringError};
use o3dsim_msgs::*;

/// A little-endian CDR `std_msgs/String` whose length prefix counts exactly `counted`.
fn string_msg(counted: &[u8]) -> Vec<u8> {
    let mut b = cdr::CDR_LE_HEADER.to_vec();
    b.extend_from_slice(&(counted.len() as u32).to_le_bytes());
    b.extend_from_slice(counted);
    b
}

#[test]
fn well_formed_strings_decode() {
    let m: StringMsg = decode(&string_msg(b"go to the sofa\0")).unwrap();
    assert_eq!(m.data, "go to the sofa");
    let empty: StringMsg = decode(&string_msg(b"\0")).unwrap();
    assert_eq!(empty.data, "");
    // Length 0 (no terminator at all) is how some DDS vendors send "": nothing is lost.
    let empty: StringMsg = decode(&string_msg(b"")).unwrap();
    assert_eq!(empty.data, "");
    let round: StringMsg = decode(&encode(&StringMsg { data: "héllo".into() }).unwrap()).unwrap();
    assert_eq!(round.data, "héllo");
}

#[test]
fn string_without_terminator_is_an_error_not_truncated() {
    let err = decode::<StringMsg>(&string_msg(b"hello")).unwrap_err();
    assert!(err.to_string().contains("NUL terminator"), "{err}");
    // The path ros2-client subscriptions take (RustDDS's CDR adapter calls cdr_encoding).
    let body = &string_msg(b"hello")[4..];
    assert!(cdr_encoding::from_bytes::<StringMsg, LittleEndian>(body).is_err());
}

#[test]
fn interior_nul_is_an_error() {
    let err = decode::<StringMsg>(&string_msg(b"go to the sofa\0\0")).unwrap_err();
    assert!(err.to_string().contains("NUL character at byte 14"), "{err}");
    assert!(decode::<StringMsg>(&string_msg(b"go\0 to the sofa\0")).is_err());
    let body = &string_msg(b"go to the sofa\0\0")[4..];
    assert!(cdr_encoding::from_bytes::<StringMsg, LittleEndian>(body).is_err());
}

#[test]
fn big_endian_strings_are_checked_too() {
    let mut b = cdr::CDR_BE_HEADER.to_vec();
    b.extend_from_slice(&5u32.to_be_bytes());
    b.extend_from_slice(b"hello");
    assert!(decode::<StringMsg>(&b).is_err());
    let mut ok = cdr::CDR_BE_HEADER.to_vec();
    ok.extend_from_slice(&6u32.to_be_bytes());
    ok.extend_from_slice(b"hello\0");
    assert_eq!(decode::<StringMsg>(&ok).unwrap().data, "hello");
}

#[test]
fn nested_and_sequence_strings_are_checked() {
    // A frame id with a NUL inside, in a TF message.
    let mut tf = TFMessage { transforms: vec![TransformStamped::default()] };
    tf.transforms[0].header.frame_id = "map".into();
    tf.transforms[0].child_frame_id = "base_link".into();
    let good = encode(&tf).unwrap();
    assert_eq!(decode::<TFMessage>(&good).unwrap(), tf);
    let i = good.windows(4).position(|w| w == b"map\0").unwrap();
    let mut bad = good.clone();
    bad[i + 1] = 0; // "m\0p\0"
    assert!(decode::<TFMessage>(&bad).is_err());
    let mut cut = good.clone();
    cut[i + 3] = b'x'; // "mapx": no terminator
    assert!(decode::<TFMessage>(&cut).is_err());

    let table = LabelTable { header: Header::default(), ids: vec![1, 2], labels: vec!["chair".into(), "sofa".into()] };
    let good = encode(&table).unwrap();
    assert_eq!(decode::<LabelTable>(&good).unwrap(), table);
    let i = good.windows(5).position(|w| w == b"sofa\0").unwrap();
    let mut bad = good;
    bad[i + 4] = b'!';
    assert!(decode::<LabelTable>(&bad).is_err());
}

#[test]
fn service_request_strings_are_checked() {
    let mut b = cdr::CDR_LE_HEADER.to_vec();
    b.extend_from_slice(&9u32.to_le_bytes());
    b.extend_from_slice(b"a.o3dsim\0");
    assert_eq!(decode::<srv::LoadMapRequest>(&b).unwrap().path, "a.o3dsim");
    let n = b.len();
    b[n - 1] = b'x';
    assert!(decode::<srv::LoadMapRequest>(&b).is_err());
}

#[test]
fn counted_bytes_are_classified() {
    assert_eq!(ros_string_from_cdr(b"ab\0"), Ok("ab"));
    assert_eq!(ros_string_from_cdr(b"ab"), Err(RosStringError::MissingTerminator { len: 2 }));
    assert_eq!(ros_string_from_cdr(b"a\0b\0"), Err(RosStringError::InteriorNul { index: 1 }));
    assert!(matches!(ros_string_from_cdr(b"\xff\0"), Err(RosStringError::Utf8(_))));
}

#[test]
fn human_readable_formats_refuse_nul_only() {
    let m: StringMsg = serde_json::from_str(r#"{"data": "go to the sofa"}"#).unwrap();
    assert_eq!(m.data, "go to the sofa");
    assert!(serde_json::from_str::<StringMsg>(r#"{"data": "go to the sofa\u0000"}"#).is_err());
}
