//! `params/llm_bridge.yaml` matches [`BridgeParams`] field for field and states its defaults.

use llm_bridge::BridgeParams;

#[test]
fn params_yaml_is_the_defaults() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/llm_bridge.yaml");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let doc: serde_norway::Value = serde_norway::from_str(&text).expect("yaml");
    let params =
        doc.get("llm_bridge").and_then(|n| n.get("ros__parameters")).cloned().expect("llm_bridge: ros__parameters:");
    for key in llm_bridge::NODE_PARAMETERS {
        assert!(params.get(*key).is_some(), "params/llm_bridge.yaml lacks the node parameter {key}");
    }
    let parsed = BridgeParams::from_ros_parameters(params.clone()).expect("fields match BridgeParams");
    assert_eq!(
        serde_json::to_value(&parsed).expect("json"),
        serde_json::to_value(BridgeParams::default()).expect("json"),
        "params/llm_bridge.yaml and the code defaults differ"
    );
    // The backend and resolver build from them.
    let _ = parsed.backend();
    let _ = parsed.resolver();
    // A misspelt key is refused, not ignored.
    let mut bad = params;
    if let serde_norway::Value::Mapping(m) = &mut bad {
        m.insert("nav2_mod".into(), "topic".into());
    }
    assert!(BridgeParams::from_ros_parameters(bad).is_err(), "unknown key accepted");
}
