//! ROS 2 parameter files (`node_name: ros__parameters: {...}`, as `ros2 run --params-file`
//! reads them) into the typed parameter structs of the nodes and the CLI.

/// The `ros__parameters` of `node_name` in the ROS 2 params YAML `text`, as `T`: keys the file
/// leaves out keep `T`'s serde defaults, and a file without that node's section gives
/// `T::default()`.
pub fn node_parameters<T>(text: &str, node_name: &str) -> Result<T, serde_norway::Error>
where
    T: serde::de::DeserializeOwned + Default,
{
    let doc: serde_norway::Value = serde_norway::from_str(text)?;
    match doc.get(node_name).and_then(|n| n.get("ros__parameters")) {
        Some(v) => serde_norway::from_value(v.clone()),
        None => Ok(T::default()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, PartialEq, serde::Deserialize)]
    #[serde(default)]
    struct P {
        radius_m: f64,
        name: String,
    }

    #[test]
    fn a_node_section_is_read_and_the_rest_keeps_defaults() {
        let text = "a:\n  ros__parameters:\n    radius_m: 0.5\nb:\n  ros__parameters:\n    name: x\n";
        assert_eq!(node_parameters::<P>(text, "a").expect("yaml"), P { radius_m: 0.5, name: String::new() });
        assert_eq!(node_parameters::<P>(text, "b").expect("yaml"), P { radius_m: 0.0, name: "x".into() });
        assert_eq!(node_parameters::<P>(text, "c").expect("yaml"), P::default(), "no section: defaults");
        assert!(node_parameters::<P>("a:\n  ros__parameters:\n    radius_m: far\n", "a").is_err());
        assert!(node_parameters::<P>("a: [", "a").is_err());
    }
}
