//! `params/llm_bridge.yaml` matches [`BridgeParams`] field for field and states its defaults.

use llm_bridge::BridgeParams;

#[test]
fn params_yaml_is_the_defaults() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/llm_bridge.yaml");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).expect("yaml");
    let params = doc
        .get("llm_bridge")
        .and_then(|n| n.get("ros__parameters"))
        .cloned()
        .expect("llm_bridge: ros__parameters:");
    let parsed: BridgeParams = serde_yaml::from_value(params).expect("fields match BridgeParams");
    assert_eq!(
        serde_json::to_value(&parsed).expect("json"),
        serde_json::to_value(BridgeParams::default()).expect("json"),
        "params/llm_bridge.yaml and the code defaults differ"
    );
    // The backend and resolver build from them.
    let _ = parsed.backend();
    let _ = parsed.resolver();
}
