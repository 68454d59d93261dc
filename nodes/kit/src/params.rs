//! ROS 2 command-line arguments (`--ros-args -p k:=v -r from:=to --params-file F`, `__ns:=`,
//! `__node:=`) and parameters from ROS 2 params YAML files, with typed getters. No DDS here.
//!
//! Precedence, lowest first: the default given to [`Params::get`], params files in order
//! (`/**` entries before the node's own entry in each file), `-p` on the command line.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use ros2_client::parameters::ParameterValue;
use serde_norway::Value;

/// Why arguments or parameters are invalid.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// A `--ros-args` flag lacks its value or has a malformed one.
    #[error("bad ROS argument {arg:?}: {why}")]
    BadArg {
        /// The argument.
        arg: String,
        /// What is wrong.
        why: &'static str,
    },
    /// A params file could not be read.
    #[error("params file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// A params file is not valid YAML of the ROS 2 layout.
    #[error("params file {path}: {why}")]
    Yaml {
        /// The file.
        path: PathBuf,
        /// Parser message.
        why: String,
    },
    /// A parameter has a value of another type than asked for.
    #[error("parameter {name}: {value} is not a {expected}: {why}")]
    Type {
        /// Parameter name.
        name: String,
        /// Its value, as YAML.
        value: String,
        /// The Rust type asked for.
        expected: &'static str,
        /// Decoder message.
        why: String,
    },
    /// A node's parameters struct does not serialise to a mapping of parameters.
    #[error("parameters struct {ty}: {why}")]
    Struct {
        /// The Rust type.
        ty: &'static str,
        /// What went wrong.
        why: String,
    },
}

/// What `--ros-args` (and legacy `__ns:=`/`__node:=`) said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p name:=value` in order (values parsed as YAML, as rcl does).
    pub params: Vec<(String, Value)>,
    /// `--params-file F` in order.
    pub params_files: Vec<PathBuf>,
    /// `-r from:=to` topic/service remaps (node-prefixed `node:from:=to` kept with the prefix
    /// stripped only when the prefix matches; see [`RosArgs::remaps_for`]).
    pub remaps: Vec<Remap>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// `-r __node:=name`.
    pub node_name: Option<String>,
    /// `--log-level L` (used as the default tracing filter when RUST_LOG is unset).
    pub log_level: Option<String>,
}

/// One `-r from:=to` rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// Node the rule is limited to (`node:from:=to`), if any.
    pub node: Option<String>,
    /// Name to replace.
    pub from: String,
    /// Replacement.
    pub to: String,
}

fn split_assign(arg: &str) -> Option<(&str, &str)> {
    arg.split_once(":=")
}

impl RosArgs {
    /// Parses a full argv (program name first) and returns the ROS arguments and the other
    /// arguments (program name included) for the node's own parser.
    pub fn parse<I, S>(argv: I) -> Result<(RosArgs, Vec<String>), ParamError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut out = RosArgs::default();
        let mut rest = Vec::new();
        let mut it = argv.into_iter().map(Into::into);
        let mut in_ros = false;
        while let Some(arg) = it.next() {
            if !in_ros {
                if arg == "--ros-args" {
                    in_ros = true;
                } else if arg.starts_with("__ns:=") || arg.starts_with("__node:=") || arg.starts_with("__name:=") {
                    out.apply_remap(&arg)?; // legacy ROS 1 style
                } else {
                    rest.push(arg);
                }
                continue;
            }
            let mut value = |flag: &str| {
                it.next().ok_or_else(|| ParamError::BadArg { arg: flag.to_string(), why: "missing value" })
            };
            match arg.as_str() {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-p" | "--param" => {
                    let v = value(&arg)?;
                    let Some((k, val)) = split_assign(&v) else {
                        return Err(ParamError::BadArg { arg: v, why: "expected name:=value" });
                    };
                    let parsed =
                        serde_norway::from_str::<Value>(val).unwrap_or_else(|_| Value::String(val.to_string()));
                    out.params.push((k.trim_start_matches('/').to_string(), parsed));
                }
                "-r" | "--remap" => {
                    let v = value(&arg)?;
                    out.apply_remap(&v)?;
                }
                "--params-file" => out.params_files.push(PathBuf::from(value(&arg)?)),
                "--log-level" => out.log_level = Some(value(&arg)?),
                "-e" | "--enclave" => {
                    value(&arg)?;
                }
                "--enable-rosout-logs"
                | "--disable-rosout-logs"
                | "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--enable-external-lib-logs"
                | "--disable-external-lib-logs" => {}
                _ => return Err(ParamError::BadArg { arg, why: "unknown --ros-args flag" }),
            }
        }
        Ok((out, rest))
    }

    fn apply_remap(&mut self, rule: &str) -> Result<(), ParamError> {
        let Some((from, to)) = split_assign(rule) else {
            return Err(ParamError::BadArg { arg: rule.into(), why: "expected from:=to" });
        };
        if to.is_empty() || from.is_empty() {
            return Err(ParamError::BadArg { arg: rule.into(), why: "empty name" });
        }
        match from {
            "__ns" => self.namespace = Some(to.to_string()),
            "__node" | "__name" => self.node_name = Some(to.to_string()),
            _ => {
                let (node, from) = match from.split_once(':') {
                    Some((n, f)) if !n.is_empty() && !n.starts_with('/') && !n.starts_with('~') => {
                        (Some(n.to_string()), f)
                    }
                    _ => (None, from),
                };
                self.remaps.push(Remap { node, from: from.to_string(), to: to.to_string() });
            }
        }
        Ok(())
    }

    /// The remap rules that apply to node `node_name`.
    pub fn remaps_for<'a>(&'a self, node_name: &'a str) -> impl Iterator<Item = &'a Remap> + 'a {
        self.remaps.iter().filter(move |r| r.node.as_deref().is_none_or(|n| n == node_name))
    }
}

/// Normalises a namespace to `/a/b` form (`/` for the root).
pub fn normalize_namespace(ns: &str) -> String {
    let parts: Vec<&str> = ns.split('/').filter(|p| !p.is_empty()).collect();
    format!("/{}", parts.join("/"))
}

/// Expands a topic name to its fully qualified form: relative names go under the namespace,
/// `~/x` under `namespace/node`.
pub fn resolve_name(name: &str, namespace: &str, node_name: &str) -> String {
    let ns = normalize_namespace(namespace);
    let join = |a: &str, b: &str| if a == "/" { format!("/{b}") } else { format!("{a}/{b}") };
    let out = if let Some(rest) = name.strip_prefix("~/") {
        join(&join(&ns, node_name), rest)
    } else if name == "~" {
        join(&ns, node_name)
    } else if name.starts_with('/') {
        name.to_string()
    } else {
        join(&ns, name)
    };
    out.trim_end_matches('/').to_string()
}

/// Applies remap rules to a topic name: both sides are resolved, the first matching rule wins.
pub fn remap_name<'a>(
    name: &str,
    namespace: &str,
    node_name: &str,
    rules: impl IntoIterator<Item = &'a Remap>,
) -> String {
    let resolved = resolve_name(name, namespace, node_name);
    for r in rules {
        if resolve_name(&r.from, namespace, node_name) == resolved {
            return resolve_name(&r.to, namespace, node_name);
        }
    }
    resolved
}

/// A node's parameter values (flattened, dot-separated names).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Params {
    values: BTreeMap<String, Value>,
}

fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, Value>) {
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                let key = match k {
                    Value::String(s) => s.clone(),
                    other => serde_norway::to_string(other).unwrap_or_default().trim().to_string(),
                };
                let name = if prefix.is_empty() { key } else { format!("{prefix}.{key}") };
                flatten(&name, v, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.clone());
        }
    }
}

/// Whether a params-file node key (`/**`, `name`, `/ns/name`, `/**/name`) applies to the node.
fn key_matches(key: &str, namespace: &str, node_name: &str) -> Option<u8> {
    let fq = resolve_name(node_name, namespace, node_name);
    let key_n = if key.starts_with('/') { key.to_string() } else { format!("/{key}") };
    if key_n == "/**" {
        Some(0)
    } else if key_n == format!("/**/{node_name}") {
        Some(1)
    } else if key_n == fq || key == node_name {
        Some(2)
    } else {
        None
    }
}

impl Params {
    /// Parameters for a node: params files then `-p` overrides, from parsed ROS arguments.
    pub fn load(args: &RosArgs, namespace: &str, node_name: &str) -> Result<Self, ParamError> {
        let mut p = Params::default();
        for f in &args.params_files {
            p.merge_file(f, namespace, node_name)?;
        }
        for (k, v) in &args.params {
            p.values.insert(k.clone(), v.clone());
        }
        Ok(p)
    }

    /// Merges the entries of one params file that apply to the node (wildcards first).
    pub fn merge_file(&mut self, path: &Path, namespace: &str, node_name: &str) -> Result<(), ParamError> {
        let text = std::fs::read_to_string(path).map_err(|source| ParamError::Io { path: path.into(), source })?;
        self.merge_yaml(&text, namespace, node_name).map_err(|why| ParamError::Yaml { path: path.into(), why })
    }

    /// Merges params YAML text (`node: {ros__parameters: {...}}`).
    pub fn merge_yaml(&mut self, text: &str, namespace: &str, node_name: &str) -> Result<(), String> {
        let doc: Value = serde_norway::from_str(text).map_err(|e| e.to_string())?;
        let Value::Mapping(top) = doc else {
            return if doc.is_null() { Ok(()) } else { Err("top level is not a mapping of node names".into()) };
        };
        let mut matched: Vec<(u8, &Value)> = Vec::new();
        for (k, v) in &top {
            let Value::String(key) = k else { continue };
            if let Some(rank) = key_matches(key, namespace, node_name) {
                let Some(params) = v.get("ros__parameters") else {
                    return Err(format!("entry {key:?} has no ros__parameters"));
                };
                matched.push((rank, params));
            }
        }
        matched.sort_by_key(|(r, _)| *r);
        for (_, v) in matched {
            flatten("", v, &mut self.values);
        }
        Ok(())
    }

    /// Sets one value (a test or a node's computed default).
    pub fn set(&mut self, name: &str, value: Value) {
        self.values.insert(name.to_string(), value);
    }

    /// The raw value of a parameter.
    pub fn raw(&self, name: &str) -> Option<&Value> {
        self.values.get(name)
    }

    /// Every parameter name and value.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.values.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// The flat `a.b.c` parameters rebuilt into a nested YAML mapping, so a node library's serde
    /// struct (`grid: {resolution_m: ..}`) can be read from them in one go.
    pub fn nested(&self) -> Value {
        fn insert(map: &mut serde_norway::Mapping, parts: &[&str], value: Value) {
            let Some((first, rest)) = parts.split_first() else { return };
            let key = Value::String((*first).to_string());
            if rest.is_empty() {
                map.insert(key, value);
                return;
            }
            let entry = map.entry(key).or_insert_with(|| Value::Mapping(Default::default()));
            if !entry.is_mapping() {
                *entry = Value::Mapping(Default::default());
            }
            if let Value::Mapping(m) = entry {
                insert(m, rest, value);
            }
        }
        let mut root = serde_norway::Mapping::new();
        for (name, value) in self.iter() {
            let parts: Vec<&str> = name.split('.').collect();
            insert(&mut root, &parts, value.clone());
        }
        Value::Mapping(root)
    }

    /// A typed parameter, or `default` when unset; an error when set with a value that does not
    /// convert (an integer for an f64 is fine).
    pub fn get<T: serde::de::DeserializeOwned>(&self, name: &str, default: T) -> Result<T, ParamError> {
        match self.values.get(name) {
            None => Ok(default),
            Some(v) => serde_norway::from_value::<T>(v.clone()).map_err(|e| ParamError::Type {
                name: name.to_string(),
                value: serde_norway::to_string(v).unwrap_or_default().trim().to_string(),
                expected: std::any::type_name::<T>(),
                why: e.to_string(),
            }),
        }
    }
}

/// The ROS 2 parameter value of a YAML value, and whether it is exact (converts back to the same
/// YAML). Booleans, integers, doubles, strings and flat arrays of one of them are exact (an array
/// of integers and doubles is a double array; an empty array or `null` is `NotSet`, so that any
/// type may be set later); anything else (nested arrays, mappings in arrays, integers beyond
/// i64) is declared as its YAML text in a string and is not exact.
pub fn parameter_value(v: &Value) -> (ParameterValue, bool) {
    let text = || ParameterValue::String(serde_norway::to_string(v).unwrap_or_default().trim().to_string());
    match v {
        Value::Null => (ParameterValue::NotSet, true),
        Value::Bool(b) => (ParameterValue::Boolean(*b), true),
        Value::Number(n) => match (n.as_i64(), n.is_f64(), n.as_f64()) {
            (Some(i), _, _) => (ParameterValue::Integer(i), true),
            (None, true, Some(f)) => (ParameterValue::Double(f), true),
            _ => (text(), false),
        },
        Value::String(s) => (ParameterValue::String(s.clone()), true),
        Value::Sequence(items) if items.is_empty() => (ParameterValue::NotSet, true),
        Value::Sequence(items) => {
            if let Some(b) = items.iter().map(Value::as_bool).collect::<Option<Vec<bool>>>() {
                (ParameterValue::BooleanArray(b), true)
            } else if let Some(i) = items.iter().map(Value::as_i64).collect::<Option<Vec<i64>>>() {
                (ParameterValue::IntegerArray(i), true)
            } else if let Some(f) =
                items.iter().map(|x| x.as_i64().map(|i| i as f64).or(x.as_f64())).collect::<Option<Vec<f64>>>()
            {
                (ParameterValue::DoubleArray(f), true)
            } else if let Some(s) = items.iter().map(|x| x.as_str().map(String::from)).collect::<Option<Vec<_>>>() {
                (ParameterValue::StringArray(s), true)
            } else {
                (text(), false)
            }
        }
        Value::Mapping(_) | Value::Tagged(_) => (text(), false),
    }
}

/// The YAML value of a ROS 2 parameter value (`NotSet` is `null`).
pub fn yaml_value(p: &ParameterValue) -> Value {
    fn seq<T: Into<Value> + Clone>(v: &[T]) -> Value {
        Value::Sequence(v.iter().cloned().map(Into::into).collect())
    }
    match p {
        ParameterValue::NotSet => Value::Null,
        ParameterValue::Boolean(b) => Value::Bool(*b),
        ParameterValue::Integer(i) => Value::from(*i),
        ParameterValue::Double(f) => Value::from(*f),
        ParameterValue::String(s) => Value::String(s.clone()),
        ParameterValue::ByteArray(b) => seq(b),
        ParameterValue::BooleanArray(b) => seq(b),
        ParameterValue::IntegerArray(i) => seq(i),
        ParameterValue::DoubleArray(f) => seq(f),
        ParameterValue::StringArray(s) => seq(s),
    }
}

/// The flat `a.b.c` parameters of a nested YAML mapping (a node's params struct serialised).
pub fn flatten_yaml(v: &Value) -> BTreeMap<String, Value> {
    let mut out = BTreeMap::new();
    flatten("", v, &mut out);
    out
}

/// The effective value of every parameter a node declares: the fields of its typed parameters
/// struct `effective` (after defaults, params files and `-p`), flattened with dots, plus every
/// parameter in `given` that the struct has no field for (they are declared too, so that
/// `ros2 param list` shows everything the node was given). The struct wins where both have a key.
pub fn declared_values<T: serde::Serialize>(
    effective: &T,
    given: &Params,
) -> Result<BTreeMap<String, Value>, ParamError> {
    let ty = std::any::type_name::<T>();
    let v = serde_norway::to_value(effective).map_err(|e| ParamError::Struct { ty, why: e.to_string() })?;
    if !v.is_mapping() {
        return Err(ParamError::Struct { ty, why: "does not serialise to a mapping".into() });
    }
    let mut out = flatten_yaml(&v);
    for (k, v) in given.iter() {
        // A given key under one of the struct's leaves (or above one) is the struct's business.
        let shadowed = out.keys().any(|s| k.starts_with(&format!("{s}.")) || s.starts_with(&format!("{k}.")));
        if !shadowed {
            out.entry(k.to_string()).or_insert_with(|| v.clone());
        }
    }
    Ok(out)
}

/// Which parameters may change while a node runs, and how a change is checked. Patterns are
/// parameter names or `prefix.*` (every name under `prefix.`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RuntimeRules {
    patterns: Vec<String>,
    /// Declared names whose value is not exactly representable (declared as YAML text): never
    /// settable.
    inexact: BTreeSet<String>,
}

impl RuntimeRules {
    /// Rules allowing the names or `prefix.*` patterns in `patterns`.
    pub fn new<S: AsRef<str>>(patterns: &[S]) -> RuntimeRules {
        RuntimeRules { patterns: patterns.iter().map(|p| p.as_ref().to_string()).collect(), inexact: BTreeSet::new() }
    }

    /// Marks `name` as declared by its YAML text (not settable).
    pub fn mark_inexact(&mut self, name: &str) {
        self.inexact.insert(name.to_string());
    }

    /// Whether `name` may change at run time.
    pub fn allows(&self, name: &str) -> bool {
        !self.inexact.contains(name)
            && self.patterns.iter().any(|p| match p.strip_suffix(".*") {
                Some(prefix) => name.strip_prefix(prefix).is_some_and(|rest| rest.starts_with('.')),
                None => p == name,
            })
    }

    /// The patterns that match none of `declared` (a node listing a name it does not have).
    pub fn unmatched<'a>(&'a self, declared: impl IntoIterator<Item = &'a str> + Clone) -> Vec<&'a str> {
        self.patterns
            .iter()
            .filter(|p| !declared.clone().into_iter().any(|d| RuntimeRules::new(&[p.as_str()]).allows(d)))
            .map(String::as_str)
            .collect()
    }

    /// Decides a remote set of `name` to `value` against the current parameters: `Ok` with the
    /// parameters as they would be after it, or `Err(reason)` (the reason `ros2 param set`
    /// prints). `check` is the node's own test of a whole parameter set (its typed struct must
    /// still decode, ranges hold).
    pub fn check_set(
        &self,
        current: &Params,
        name: &str,
        value: &ParameterValue,
        check: &dyn Fn(&Params) -> Result<(), String>,
    ) -> Result<Params, String> {
        if self.inexact.contains(name) {
            return Err(format!("parameter '{name}' has a structured value and cannot be set at run time"));
        }
        if !self.allows(name) {
            return Err(format!(
                "parameter '{name}' is read-only while the node runs (it is used at start only); \
                 restart the node with -p {name}:=VALUE to change it"
            ));
        }
        if matches!(value, ParameterValue::NotSet) {
            return Err(format!("parameter '{name}' cannot be unset"));
        }
        let mut next = current.clone();
        next.set(name, yaml_value(value));
        check(&next).map_err(|why| format!("parameter '{name}' refused: {why}"))?;
        Ok(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_ros_args() {
        let (a, rest) = RosArgs::parse(argv(
            "node --foo --ros-args -p rate:=2.5 -p name:=hello -p flag:=true -r /rgb/image_raw:=/cam/rgb -r __ns:=/robot1 -r __node:=ingest --params-file p.yaml --log-level debug -- --bar",
        ))
        .unwrap();
        assert_eq!(rest, vec!["node", "--foo", "--bar"]);
        assert_eq!(a.namespace.as_deref(), Some("/robot1"));
        assert_eq!(a.node_name.as_deref(), Some("ingest"));
        assert_eq!(a.params_files, vec![PathBuf::from("p.yaml")]);
        assert_eq!(a.log_level.as_deref(), Some("debug"));
        assert_eq!(a.params[0], ("rate".into(), Value::from(2.5)));
        assert_eq!(a.params[2].1, Value::Bool(true));
        assert_eq!(a.remaps, vec![Remap { node: None, from: "/rgb/image_raw".into(), to: "/cam/rgb".into() }]);
        assert!(RosArgs::parse(argv("n --ros-args -p novalue")).is_err());
        assert!(RosArgs::parse(argv("n --ros-args -p")).is_err());
        assert!(RosArgs::parse(argv("n --ros-args --bogus")).is_err());
        let (legacy, _) = RosArgs::parse(argv("n __ns:=/a __node:=b")).unwrap();
        assert_eq!((legacy.namespace.as_deref(), legacy.node_name.as_deref()), (Some("/a"), Some("b")));
    }

    #[test]
    fn resolves_and_remaps() {
        assert_eq!(resolve_name("rgb/image", "/robot", "n"), "/robot/rgb/image");
        assert_eq!(resolve_name("/tf", "/robot", "n"), "/tf");
        assert_eq!(resolve_name("~/status", "/", "n"), "/n/status");
        assert_eq!(resolve_name("x", "", "n"), "/x");
        let (a, _) = RosArgs::parse(argv("n --ros-args -r image:=/cam/image -r other:x:=/y -r n:depth:=/d")).unwrap();
        assert_eq!(remap_name("image", "/", "n", a.remaps_for("n")), "/cam/image");
        assert_eq!(remap_name("/image", "/", "n", a.remaps_for("n")), "/cam/image");
        assert_eq!(remap_name("x", "/", "n", a.remaps_for("n")), "/x");
        assert_eq!(remap_name("depth", "/", "n", a.remaps_for("n")), "/d");
    }

    #[test]
    fn params_files_and_overrides() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    use_sim_time: true\n    rate: 1\nrgbd_ingest:\n  ros__parameters:\n    rate: 30.0\n    sync:\n      max_stamp_diff_ms: 5\n    topics: [a, b]\nother:\n  ros__parameters:\n    rate: 99\n",
        )
        .unwrap();
        let (a, _) = RosArgs::parse(vec![
            "n".to_string(),
            "--ros-args".into(),
            "--params-file".into(),
            f.display().to_string(),
            "-p".into(),
            "sync.max_stamp_diff_ms:=7".into(),
        ])
        .unwrap();
        let p = Params::load(&a, "/", "rgbd_ingest").unwrap();
        assert!(p.get("use_sim_time", false).unwrap());
        assert_eq!(p.get("rate", 0.0f64).unwrap(), 30.0);
        assert_eq!(p.get("sync.max_stamp_diff_ms", 0i64).unwrap(), 7);
        assert_eq!(p.get("topics", Vec::<String>::new()).unwrap(), vec!["a", "b"]);
        assert_eq!(p.get("missing", 3u32).unwrap(), 3);
        assert!(p.get::<bool>("rate", false).is_err());
        let p2 = Params::load(&a, "/robot", "other").unwrap();
        assert_eq!(p2.get("rate", 0i64).unwrap(), 99);
        let mut p3 = Params::default();
        assert!(p3.merge_yaml("n:\n  rate: 1\n", "/", "n").is_err());
        std::fs::write(&f, "[not: valid").unwrap();
        assert!(Params::load(&a, "/", "n").is_err());
    }

    #[test]
    fn yaml_values_become_typed_ros_parameters_and_back() {
        use ParameterValue as P;
        let v = |s: &str| serde_norway::from_str::<Value>(s).unwrap();
        assert_eq!(parameter_value(&v("true")), (P::Boolean(true), true));
        assert_eq!(parameter_value(&v("3")), (P::Integer(3), true));
        assert_eq!(parameter_value(&v("0.05")), (P::Double(0.05), true));
        assert_eq!(parameter_value(&v("map")), (P::String("map".into()), true));
        assert_eq!(parameter_value(&v("''")), (P::String(String::new()), true));
        assert_eq!(parameter_value(&v("~")), (P::NotSet, true));
        assert_eq!(parameter_value(&v("[]")), (P::NotSet, true));
        assert_eq!(parameter_value(&v("[true, false]")), (P::BooleanArray(vec![true, false]), true));
        assert_eq!(parameter_value(&v("[1, 2]")), (P::IntegerArray(vec![1, 2]), true));
        assert_eq!(parameter_value(&v("[1, 2.5]")), (P::DoubleArray(vec![1.0, 2.5]), true));
        assert_eq!(parameter_value(&v("[a, b]")), (P::StringArray(vec!["a".into(), "b".into()]), true));
        // Not representable: declared as YAML text, marked inexact.
        assert!(!parameter_value(&v("[[1, 2], [3]]")).1);
        assert!(!parameter_value(&v("18446744073709551615")).1);
        assert!(matches!(parameter_value(&v("[a, 1]")), (P::String(_), false)));
        for s in ["true", "3", "0.05", "map", "[true]", "[1, 2]", "[1.5, 2.5]", "[a, b]"] {
            assert_eq!(yaml_value(&parameter_value(&v(s)).0), v(s), "{s}");
        }
        assert_eq!(yaml_value(&P::NotSet), Value::Null);
    }

    #[derive(Debug, serde::Serialize, serde::Deserialize, PartialEq)]
    #[serde(default)]
    struct Inner {
        resolution_m: f64,
        cells: u32,
    }
    #[derive(Debug, serde::Serialize, serde::Deserialize, PartialEq)]
    #[serde(default)]
    struct Outer {
        frame_id: String,
        grid: Inner,
        service_mapping: Option<String>,
    }
    impl Default for Inner {
        fn default() -> Self {
            Inner { resolution_m: 0.05, cells: 10 }
        }
    }
    impl Default for Outer {
        fn default() -> Self {
            Outer { frame_id: "map".into(), grid: Inner::default(), service_mapping: None }
        }
    }

    #[test]
    fn a_typed_struct_is_declared_flat_with_its_defaults_and_the_other_given_parameters() {
        let mut given = Params::default();
        given.merge_yaml("n:\n  ros__parameters:\n    grid: {resolution_m: 1}\n    extra: 7\n", "/", "n").unwrap();
        let effective: Outer = serde_norway::from_value(given.nested()).unwrap();
        let d = declared_values(&effective, &given).unwrap();
        let keys: Vec<&str> = d.keys().map(String::as_str).collect();
        assert_eq!(keys, vec!["extra", "frame_id", "grid.cells", "grid.resolution_m", "service_mapping"]);
        // The struct's type wins: the integer 1 in the file is a double parameter.
        assert_eq!(parameter_value(&d["grid.resolution_m"]).0, ParameterValue::Double(1.0));
        assert_eq!(parameter_value(&d["grid.cells"]).0, ParameterValue::Integer(10));
        assert_eq!(parameter_value(&d["extra"]).0, ParameterValue::Integer(7));
        assert_eq!(parameter_value(&d["service_mapping"]).0, ParameterValue::NotSet);
        assert!(declared_values(&3u32, &given).is_err(), "not a mapping");
    }

    #[test]
    fn runtime_rules_accept_safe_typed_sets_and_refuse_the_rest_with_a_reason() {
        let rules = RuntimeRules::new(&["frame_id", "grid.*"]);
        assert!(rules.allows("frame_id") && rules.allows("grid.resolution_m") && rules.allows("grid.cells"));
        assert!(!rules.allows("grid") && !rules.allows("gridx.a") && !rules.allows("map_path"));
        assert_eq!(rules.unmatched(["frame_id", "grid.cells"]), Vec::<&str>::new());
        assert_eq!(RuntimeRules::new(&["nope", "grid.*"]).unmatched(["grid.cells"]), vec!["nope"]);
        let mut current = Params::default();
        current.set("frame_id", Value::from("map"));
        current.set("grid.cells", Value::from(10));
        current.set("map_path", Value::from("a.o3dsim"));
        let check = |p: &Params| serde_norway::from_value::<Outer>(p.nested()).map(|_| ()).map_err(|e| e.to_string());
        // Safe and well typed: accepted, the next parameters carry it.
        let next = rules.check_set(&current, "frame_id", &ParameterValue::String("world".into()), &check).unwrap();
        assert_eq!(next.get("frame_id", String::new()).unwrap(), "world");
        let next = rules.check_set(&current, "grid.cells", &ParameterValue::Integer(20), &check).unwrap();
        assert_eq!(next.get("grid.cells", 0u32).unwrap(), 20);
        // Read-only at run time: refused, the reason says so and how to change it.
        let e = rules.check_set(&current, "map_path", &ParameterValue::String("b".into()), &check).unwrap_err();
        assert!(e.contains("read-only") && e.contains("-p map_path:="), "{e}");
        // Safe name, value the struct cannot take (u32 from a negative): refused with the decoder's reason.
        let e = rules.check_set(&current, "grid.cells", &ParameterValue::Integer(-1), &check).unwrap_err();
        assert!(e.contains("grid.cells") && e.contains("refused"), "{e}");
        // Unsetting is refused; inexact values are never settable.
        assert!(rules.check_set(&current, "frame_id", &ParameterValue::NotSet, &check).is_err());
        let mut r2 = rules.clone();
        r2.mark_inexact("grid.cells");
        assert!(r2
            .check_set(&current, "grid.cells", &ParameterValue::Integer(3), &check)
            .unwrap_err()
            .contains("structured"));
    }
}
