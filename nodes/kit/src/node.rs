//! The node context every o3dsim node is built on: name/namespace, `ROS_DOMAIN_ID`, parameters
//! (params YAML + `--ros-args`), remapped publishers and subscriptions on ros2-client, a
//! SIGINT/SIGTERM shutdown flag and tracing logs.
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! use o3dsim_kit::{node::NodeCtx, qos};
//! o3dsim_kit::logging::init("info");
//! let (mut ctx, _rest) = NodeCtx::from_env("map_server")?;
//! let rate_hz: f64 = ctx.param("rate_hz", 1.0)?;
//! let publ = ctx.publisher::<o3dsim_msgs::OccupancyGrid>("map", qos::latched())?;
//! while !ctx.shutdown().requested() {
//!     // publ.publish(grid)?; ...
//!     ctx.shutdown().sleep(std::time::Duration::from_secs_f64(1.0 / rate_hz));
//! }
//! # Ok(()) }
//! ```

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use o3dsim_msgs::RosMessage;
use ros2_client::parameters::ParameterValue;
use ros2_client::qos::QosProfile;
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions};

use crate::clock::{Clock, CLOCK_TOPIC};
use crate::params::{
    declared_values, normalize_namespace, parameter_value, remap_name, yaml_value, ParamError, Params, RosArgs,
    RuntimeRules,
};

/// Re-export: a typed ROS 2 publisher (`publish(msg)`).
pub type Publisher<T> = ros2_client::Publisher<T>;
/// Re-export: a typed ROS 2 subscription (`take()`, `async_stream()`).
pub type Subscription<T> = ros2_client::Subscription<T>;

/// Why a node could not start or create an endpoint.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Arguments or parameters are invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// `ROS_DOMAIN_ID` is not a number in 0..=232.
    #[error("ROS_DOMAIN_ID={0:?} is not a domain id (0..=232)")]
    DomainId(String),
    /// A node or topic name is not a valid ROS name.
    #[error("invalid ROS name {name:?}: {why}")]
    Name {
        /// The name.
        name: String,
        /// Validator's message.
        why: String,
    },
    /// The type name is not `package/msg/Type`.
    #[error("type name {0:?} is not package/msg/Type")]
    TypeName(&'static str),
    /// The `nav2_distro` parameter names no supported NavigateToPose layout.
    #[error("nav2_distro {0:?} is not jazzy or humble")]
    Nav2Distro(String),
    /// The `service_mapping` parameter names no mapping.
    #[error("service_mapping {0:?} is not auto, enhanced, cyclone or basic")]
    ServiceMapping(String),
    /// DDS refused to create the participant, node, topic, publisher or subscription.
    #[error("DDS {what}: {message}")]
    Dds {
        /// The operation.
        what: &'static str,
        /// The middleware's error.
        message: String,
    },
}

fn dds<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> NodeError {
    move |e| NodeError::Dds { what, message: format!("{e:?}") }
}

/// Process-wide shutdown flag, set by SIGINT/SIGTERM (or [`Shutdown::request`]).
#[derive(Debug, Clone)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
}

static SHUTDOWN: OnceLock<Arc<AtomicBool>> = OnceLock::new();

impl Shutdown {
    /// The process's flag; installs the SIGINT/SIGTERM handler on first use.
    pub fn install() -> Shutdown {
        let flag = SHUTDOWN
            .get_or_init(|| {
                let flag = Arc::new(AtomicBool::new(false));
                let f = flag.clone();
                if let Err(e) = ctrlc::set_handler(move || {
                    if f.swap(true, Ordering::SeqCst) {
                        // Second signal: the user insists.
                        std::process::exit(130);
                    }
                }) {
                    tracing::warn!("cannot install the SIGINT/SIGTERM handler: {e}");
                }
                flag
            })
            .clone();
        Shutdown { flag }
    }

    /// A flag not tied to signals (tests, embedded runs).
    pub fn manual() -> Shutdown {
        Shutdown { flag: Arc::new(AtomicBool::new(false)) }
    }

    /// True once shutdown was asked for.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Asks for shutdown.
    pub fn request(&self) {
        self.flag.store(true, Ordering::SeqCst);
    }

    /// Sleeps up to `d`, returning early (false) when shutdown is requested.
    pub fn sleep(&self, d: Duration) -> bool {
        let end = Instant::now() + d;
        while !self.requested() {
            let now = Instant::now();
            if now >= end {
                return true;
            }
            std::thread::sleep((end - now).min(Duration::from_millis(20)));
        }
        false
    }

    /// Resolves when shutdown is requested (polls every 20 ms); for `futures::select!`.
    pub async fn wait(&self) {
        while !self.requested() {
            smol::Timer::after(Duration::from_millis(20)).await;
        }
    }
}

/// The usage text every node prints for `--help`.
pub fn usage(node: &str) -> String {
    format!(
        "{node}: an o3dsim ROS 2 node (see README.md, Nodes)\n\n\
         usage: {node} [--ros-args [--params-file params/{node}.yaml] [-p name:=value]... [-r from:=to]... [-r __node:=NAME] [-r __ns:=/NS]]\n\n\
         DDS domain from ROS_DOMAIN_ID (default 0); parameters and their defaults: params/{node}.yaml.\n\
         Stops cleanly on SIGINT/SIGTERM."
    )
}

/// ros2-client's `Message` for an o3dsim serde type (a newtype here, for the orphan rule):
/// services and actions are typed by it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct Ros<T>(pub T);
impl<T: serde::Serialize + serde::de::DeserializeOwned> ros2_client::Message for Ros<T> {}

/// The request/reply wire mapping a `service_mapping` parameter names: `enhanced` (what
/// rmw_fastrtps and rmw_cyclonedds speak), `cyclone` or `basic`.
pub fn service_mapping(name: &str) -> Result<ros2_client::ServiceMapping, NodeError> {
    match name {
        "enhanced" => Ok(ros2_client::ServiceMapping::Enhanced),
        "cyclone" => Ok(ros2_client::ServiceMapping::Cyclone),
        "basic" => Ok(ros2_client::ServiceMapping::Basic),
        other => Err(NodeError::ServiceMapping(other.to_string())),
    }
}

/// The request/reply mapping a node uses, where it came from, and what to warn about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MappingChoice {
    /// The mapping for the node's services and actions.
    pub mapping: ros2_client::ServiceMapping,
    /// Why: `service_mapping parameter`, `RMW_IMPLEMENTATION=...` or `default`.
    pub source: String,
    /// A warning to log: the `RMW_IMPLEMENTATION` names an rmw whose mapping is not known here.
    pub warning: Option<String>,
}

/// Decides the request/reply mapping from the `service_mapping` parameter (`param`; `None`, empty
/// or `auto` = not set) and the `RMW_IMPLEMENTATION` value (`rmw`, passed in, not read here).
/// An explicit parameter wins; else `rmw_cyclonedds_cpp` gives `cyclone`, `rmw_fastrtps_cpp` and
/// `rmw_fastrtps_dynamic_cpp` give `enhanced`, any other rmw gives `enhanced` with a warning
/// naming it, and no (or an empty) `RMW_IMPLEMENTATION` gives `enhanced` (Jazzy's default rmw is
/// Fast DDS). An unknown parameter value is an error.
pub fn decide_service_mapping(param: Option<&str>, rmw: Option<&str>) -> Result<MappingChoice, NodeError> {
    let choice = |mapping, source: String, warning| Ok(MappingChoice { mapping, source, warning });
    if let Some(p) = param.map(str::trim).filter(|p| !p.is_empty() && *p != "auto") {
        return choice(service_mapping(p)?, "service_mapping parameter".into(), None);
    }
    let Some(rmw) = rmw.map(str::trim).filter(|r| !r.is_empty()) else {
        return choice(ros2_client::ServiceMapping::Enhanced, "default".into(), None);
    };
    let source = format!("RMW_IMPLEMENTATION={rmw}");
    match rmw {
        "rmw_cyclonedds_cpp" => choice(ros2_client::ServiceMapping::Cyclone, source, None),
        "rmw_fastrtps_cpp" | "rmw_fastrtps_dynamic_cpp" => choice(ros2_client::ServiceMapping::Enhanced, source, None),
        other => {
            let warning = format!(
                "RMW_IMPLEMENTATION={other:?} has no known request/reply mapping here; using enhanced \
                 (set the service_mapping parameter to enhanced, cyclone or basic to choose)"
            );
            choice(ros2_client::ServiceMapping::Enhanced, source, Some(warning))
        }
    }
}

/// How far automatic DDS discovery reaches: Jazzy's `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// `OFF`: announce nothing and advertise no address.
    Off,
    /// `LOCALHOST`: this machine only (loopback).
    Localhost,
    /// `SUBNET` (Jazzy's default): multicast on every interface.
    Subnet,
    /// `SYSTEM_DEFAULT`: the middleware's default, for RustDDS the same as `SUBNET`.
    SystemDefault,
}

/// The discovery variables of a node's environment, as values (see [`DiscoveryEnv::from_env`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DiscoveryEnv {
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
    pub automatic_discovery_range: Option<String>,
    /// `ROS_STATIC_PEERS` (`;`-separated hosts).
    pub static_peers: Option<String>,
    /// `ROS_LOCALHOST_ONLY` (deprecated in Jazzy; `1` still means localhost).
    pub localhost_only: Option<String>,
}

impl DiscoveryEnv {
    /// Reads the three variables from the process environment.
    pub fn from_env() -> DiscoveryEnv {
        let var = |k: &str| std::env::var(k).ok();
        DiscoveryEnv {
            automatic_discovery_range: var("ROS_AUTOMATIC_DISCOVERY_RANGE"),
            static_peers: var("ROS_STATIC_PEERS"),
            localhost_only: var("ROS_LOCALHOST_ONLY"),
        }
    }
}

/// What the DDS participant is built with, decided by [`decide_discovery`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiscoveryPlan {
    /// The range in effect.
    pub range: DiscoveryRange,
    /// RustDDS `with_only_networks`: the interface addresses used for multicast and advertised
    /// as locators (`None` = every interface, `Some(empty)` = none).
    pub only_networks: Option<Vec<std::net::IpAddr>>,
    /// RustDDS `same_host_loopback`: also announce to the well-known SPDP ports on 127.0.0.1.
    pub same_host_loopback: bool,
    /// The `ROS_STATIC_PEERS` entries (not honoured: RustDDS 0.15 has no initial-peers option).
    pub static_peers: Vec<String>,
    /// What to log as warnings (invalid values, what is not honoured).
    pub warnings: Vec<String>,
}

/// Decides the participant's discovery settings from the Jazzy variables, as far as RustDDS
/// 0.15's `DomainParticipantBuilder` allows (`with_only_networks`, `same_host_loopback`; it has
/// no initial-peers list). As rcl does: the values are case-sensitive, unset or empty means
/// `SUBNET`, an invalid value means `LOCALHOST` (with a warning), and `ROS_LOCALHOST_ONLY=1`
/// wins over both variables (with a deprecation warning).
pub fn decide_discovery(env: &DiscoveryEnv) -> DiscoveryPlan {
    let mut warnings = Vec::new();
    let static_peers: Vec<String> = env
        .static_peers
        .as_deref()
        .unwrap_or("")
        .split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| p.trim().to_string())
        .collect();
    let localhost_only = env.localhost_only.as_deref().map(str::trim) == Some("1");
    let range = if localhost_only {
        warnings.push(
            "ROS_LOCALHOST_ONLY is deprecated but still honoured: discovery range LOCALHOST; \
             ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS are ignored"
                .to_string(),
        );
        DiscoveryRange::Localhost
    } else {
        match env.automatic_discovery_range.as_deref().unwrap_or("") {
            "" | "SUBNET" => DiscoveryRange::Subnet,
            "SYSTEM_DEFAULT" => DiscoveryRange::SystemDefault,
            "LOCALHOST" => DiscoveryRange::Localhost,
            "OFF" => DiscoveryRange::Off,
            other => {
                warnings.push(format!(
                    "invalid ROS_AUTOMATIC_DISCOVERY_RANGE={other:?} (OFF, LOCALHOST, SUBNET or SYSTEM_DEFAULT), assuming LOCALHOST"
                ));
                DiscoveryRange::Localhost
            }
        }
    };
    if !static_peers.is_empty() && !localhost_only {
        let reach = match range {
            DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => "they are found only if multicast reaches them",
            DiscoveryRange::Localhost | DiscoveryRange::Off => "they will not be discovered",
        };
        warnings.push(format!(
            "ROS_STATIC_PEERS={:?} is not honoured (RustDDS 0.15 has no initial-peers option): {reach}",
            static_peers.join(";")
        ));
    }
    let (only_networks, same_host_loopback) = match range {
        DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => (None, true),
        DiscoveryRange::Localhost => (Some(vec![std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)]), true),
        DiscoveryRange::Off => (Some(Vec::new()), false),
    };
    DiscoveryPlan { range, only_networks, same_host_loopback, static_peers, warnings }
}

/// A DDS participant on `domain_id` built as `plan` says.
fn build_participant(domain_id: u16, plan: &DiscoveryPlan) -> Result<rustdds::DomainParticipant, NodeError> {
    let mut builder = rustdds::DomainParticipantBuilder::new(domain_id).same_host_loopback(plan.same_host_loopback);
    if let Some(nets) = &plan.only_networks {
        builder = builder.with_only_networks(nets.iter().copied());
    }
    builder.build().map_err(dds("participant"))
}

/// The `ROS_DOMAIN_ID` from the environment (0 when unset or empty).
pub fn domain_id_from_env() -> Result<u16, NodeError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => s.trim().parse::<u16>().ok().filter(|d| *d <= 232).ok_or(NodeError::DomainId(s)),
    }
}

/// Splits `package/msg/Type` for ros2-client.
pub fn message_type_name<T: RosMessage>() -> Result<MessageTypeName, NodeError> {
    let mut parts = T::TYPE_NAME.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some(_), Some(ty), None) => Ok(MessageTypeName::new(pkg, ty)),
        _ => Err(NodeError::TypeName(T::TYPE_NAME)),
    }
}

/// The built-in parameter every ROS 2 node has.
pub const USE_SIM_TIME: &str = "use_sim_time";

/// One parameter change made from outside (`ros2 param set`).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamChange {
    /// Flat name (`grid.resolution_m`).
    pub name: String,
    /// The new value, as YAML.
    pub value: serde_norway::Value,
}

/// Parameters as remote sets left them, shared with the validator and set action.
#[derive(Debug, Default)]
struct LiveParams {
    params: Params,
    changes: Vec<ParamChange>,
}

/// A node's own check of a whole parameter set (`Err(reason)` refuses a set).
type ParamCheck = dyn Fn(&Params) -> Result<(), String> + Send + Sync;

fn decode_typed<P: serde::de::DeserializeOwned>(params: &Params) -> Result<P, ParamError> {
    serde_norway::from_value(params.nested()).map_err(|e| ParamError::Type {
        name: "(all)".into(),
        value: "the node's parameters".into(),
        expected: std::any::type_name::<P>(),
        why: e.to_string(),
    })
}

/// A node about to start: its parsed arguments and parameters, and what it will declare.
/// `NodeCtx::builder_from_env(NAME)`, then [`NodeBuilder::typed`] / [`NodeBuilder::declare`] /
/// [`NodeBuilder::runtime`], then [`NodeBuilder::start`].
pub struct NodeBuilder {
    args: RosArgs,
    name: String,
    namespace: String,
    params: Params,
    declared: BTreeMap<String, serde_norway::Value>,
    runtime: Vec<String>,
    checks: Vec<Box<ParamCheck>>,
}

impl NodeBuilder {
    /// A builder for a node named `default_name` (unless `__node:=` renames it); reads the
    /// params files. Every given parameter is declared.
    pub fn new(default_name: &str, args: RosArgs) -> Result<NodeBuilder, NodeError> {
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_string());
        let namespace = normalize_namespace(args.namespace.as_deref().unwrap_or("/"));
        let params = Params::load(&args, &namespace, &name)?;
        let declared = params.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        Ok(NodeBuilder { args, name, namespace, params, declared, runtime: Vec::new(), checks: Vec::new() })
    }

    /// The parameters given (params files, `-p`).
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Reads the typed parameters struct `P` and declares each of its fields with its effective
    /// value (defaults included); a runtime set must leave `P` decodable.
    pub fn typed<P>(&mut self) -> Result<P, NodeError>
    where
        P: serde::Serialize + serde::de::DeserializeOwned + 'static,
    {
        let p: P = decode_typed(&self.params)?;
        self.declared = declared_values(&p, &self.params)?;
        self.checks.push(Box::new(|params: &Params| {
            serde_norway::from_value::<P>(params.nested()).map(|_| ()).map_err(|e| e.to_string())
        }));
        Ok(p)
    }

    /// Reads one parameter (its given value, else `default`) and declares it with that value.
    pub fn declare<T>(&mut self, name: &str, default: T) -> Result<T, NodeError>
    where
        T: serde::Serialize + serde::de::DeserializeOwned,
    {
        let v = self.params.get(name, default)?;
        let yaml = serde_norway::to_value(&v)
            .map_err(|e| ParamError::Struct { ty: std::any::type_name::<T>(), why: e.to_string() })?;
        self.declared.insert(name.to_string(), yaml);
        Ok(v)
    }

    /// Allows `ros2 param set` of these names (or `prefix.*` patterns) while the node runs.
    pub fn runtime<S: AsRef<str>>(&mut self, patterns: &[S]) -> &mut Self {
        self.runtime.extend(patterns.iter().map(|p| p.as_ref().to_string()));
        self
    }

    /// Adds a check of the whole parameter set that every runtime set must pass (ranges,
    /// relations between parameters); `Err(reason)` refuses the set with that reason.
    pub fn check(&mut self, check: impl Fn(&Params) -> Result<(), String> + Send + Sync + 'static) -> &mut Self {
        self.checks.push(Box::new(check));
        self
    }

    /// The parameters this node will declare, flat name → value.
    pub fn declared(&self) -> &BTreeMap<String, serde_norway::Value> {
        &self.declared
    }

    /// Opens the DDS participant and starts the node with its parameters declared.
    pub fn start(self) -> Result<NodeCtx, NodeError> {
        let NodeBuilder { args, name, namespace, params, declared, runtime, checks } = self;
        let mut rules = RuntimeRules::new(&runtime);
        rules.mark_inexact(USE_SIM_TIME); // ros2-client checks it itself; never reaches the validator
        let mut options = NodeOptions::new().enable_rosout(true);
        for (k, v) in &declared {
            let (pv, exact) = parameter_value(v);
            if !exact {
                rules.mark_inexact(k);
            }
            options = options.declare_parameter(k, pv);
        }
        for p in rules.unmatched(declared.keys().map(String::as_str)) {
            tracing::warn!(pattern = p, "runtime parameter pattern matches no declared parameter");
        }
        let use_sim_time = matches!(declared.get(USE_SIM_TIME), Some(serde_norway::Value::Bool(true)));
        let live = Arc::new(Mutex::new(LiveParams { params: params.clone(), changes: Vec::new() }));
        // ros2-client validates and "sets" every declared value when the node is created: until
        // it exists, everything passes and nothing is recorded as a change.
        let armed = Arc::new(AtomicBool::new(false));
        let validator = {
            let (live, armed) = (live.clone(), armed.clone());
            move |name: &str, value: &ParameterValue| -> Result<(), String> {
                if !armed.load(Ordering::SeqCst) {
                    return Ok(());
                }
                let current = live.lock().map_err(|_| "parameter state poisoned".to_string())?.params.clone();
                let check_all = |p: &Params| checks.iter().try_for_each(|c| c(p));
                let r = rules.check_set(&current, name, value, &check_all).map(|_| ());
                if let Err(why) = &r {
                    tracing::warn!(param = name, "parameter set refused: {why}");
                }
                r
            }
        };
        let set_action = {
            let (live, armed) = (live.clone(), armed.clone());
            move |name: &str, value: &ParameterValue| -> Result<(), String> {
                if !armed.load(Ordering::SeqCst) {
                    return Ok(());
                }
                let mut live = live.lock().map_err(|_| "parameter state poisoned".to_string())?;
                let value = yaml_value(value);
                live.params.set(name, value.clone());
                live.changes.push(ParamChange { name: name.to_string(), value });
                Ok(())
            }
        };
        let options = options.parameter_validator(Box::new(validator)).parameter_set_action(Box::new(set_action));

        let domain_id = domain_id_from_env()?;
        let discovery = decide_discovery(&DiscoveryEnv::from_env());
        for w in &discovery.warnings {
            tracing::warn!("{w}");
        }
        let context =
            Context::from_domain_participant(build_participant(domain_id, &discovery)?).map_err(dds("context"))?;
        let node_name = NodeName::new(&namespace, &name)
            .map_err(|e| NodeError::Name { name: format!("{namespace}/{name}"), why: format!("{e:?}") })?;
        let mut node = context.new_node(node_name, options).map_err(dds("node"))?;
        armed.store(true, Ordering::SeqCst);
        let spinner = SpinnerThread::start(&mut node);
        let clock = clock_of(&mut node, use_sim_time)?;
        tracing::info!(node = %format!("{}/{}", namespace.trim_end_matches('/'), name), domain_id, discovery = ?discovery.range, parameters = declared.len(), use_sim_time, "node started");
        let shutdown = Shutdown::install();
        Ok(NodeCtx {
            name,
            namespace,
            args,
            params,
            live,
            clock,
            node,
            _spinner: spinner,
            context,
            shutdown,
            domain_id,
        })
    }
}

/// The node's clock: a best-effort, keep-last-1 reader of `/clock` (rclcpp's `ClockQoS`; it
/// matches reliable and best-effort publishers).
fn clock_of(node: &mut ros2_client::Node, use_sim_time: bool) -> Result<Clock, NodeError> {
    // Only under use_sim_time: ros2-client's spinner already reads /clock as
    // builtin_interfaces/Time, and RustDDS logs an ERROR for a second type on the same topic.
    if !use_sim_time {
        return Ok(Clock::wall());
    }
    let qos = QosProfile::subscription_default().history(ros2_client::qos::History::KeepLast { depth: 1 });
    let name =
        Name::parse(CLOCK_TOPIC).map_err(|e| NodeError::Name { name: CLOCK_TOPIC.into(), why: format!("{e:?}") })?;
    let topic = node.create_topic(&name, message_type_name::<crate::play::Clock>()?, &qos).map_err(dds("topic"))?;
    let sub = node.create_subscription::<crate::play::Clock>(&topic, Some(qos)).map_err(dds("subscription"))?;
    Ok(Clock::with_subscription(sub, use_sim_time))
}

/// A running ROS 2 node: parameters, remapping, endpoints, shutdown.
pub struct NodeCtx {
    name: String,
    namespace: String,
    args: RosArgs,
    params: Params,
    /// Parameters as remote sets left them, and the changes not yet taken.
    live: Arc<Mutex<LiveParams>>,
    /// ROS time (its `/clock` reader drops before the node and participant).
    clock: Clock,
    // Fields drop top to bottom, and this order is what makes a clean stop quiet: the node
    // first (its own Drop tells the spinner to stop, once), then the spinner thread is waited
    // for (it drops its parameter services and discovery readers while the DDS participant is
    // still up), then the context, the participant's last owner. Dropped the other way round,
    // ros2-client logs `Cannot notify spin task to stop` (a second stop message) and RustDDS
    // `Cannot remove Writer` (writers dropped after the participant's event loop ended).
    node: ros2_client::Node,
    _spinner: SpinnerThread, // held for its Drop (see above)
    context: Context,
    shutdown: Shutdown,
    domain_id: u16,
}

/// How long dropping a [`NodeCtx`] waits for the spinner thread to wind down before leaving it
/// to the process exit.
const SPINNER_STOP_WAIT: Duration = Duration::from_secs(2);

/// The ros2-client spinner's thread, waited for on drop (see the field order of [`NodeCtx`]).
struct SpinnerThread {
    finished: Option<std::sync::mpsc::Receiver<()>>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl SpinnerThread {
    /// Runs the node's spinner (graph and parameter services) on its own thread.
    fn start(node: &mut ros2_client::Node) -> SpinnerThread {
        let none = SpinnerThread { finished: None, handle: None };
        let spinner = match node.spinner() {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("no ros2 spinner (graph/parameter services off): {e:?}");
                return none;
            }
        };
        let (tx, rx) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new().name("ros2-spinner".into()).spawn(move || {
            if let Err(e) = smol::block_on(spinner.spin()) {
                tracing::warn!("ros2 spinner stopped: {e:?}");
            }
            let _ = tx.send(());
        });
        match spawned {
            Ok(handle) => SpinnerThread { finished: Some(rx), handle: Some(handle) },
            Err(e) => {
                tracing::warn!("cannot start the ros2 spinner thread: {e}");
                none
            }
        }
    }
}

impl Drop for SpinnerThread {
    fn drop(&mut self) {
        let (Some(finished), Some(handle)) = (self.finished.take(), self.handle.take()) else {
            return;
        };
        match finished.recv_timeout(SPINNER_STOP_WAIT) {
            // Done (or its thread panicked and dropped the sender): join to reap it.
            Ok(()) | Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                let _ = handle.join();
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                tracing::warn!("ros2 spinner did not stop within {SPINNER_STOP_WAIT:?}; left to the process exit");
            }
        }
    }
}

impl NodeCtx {
    /// Starts a node from the process arguments and environment; returns it and the arguments
    /// that were not ROS arguments (program name first) for the node's own CLI parser.
    /// `--help`/`-h` (outside `--ros-args`) prints the usage and exits before any DDS traffic.
    pub fn from_env(default_name: &str) -> Result<(NodeCtx, Vec<String>), NodeError> {
        let (args, rest) = RosArgs::parse(std::env::args())?;
        if rest.iter().skip(1).any(|a| a == "--help" || a == "-h") {
            println!("{}", usage(default_name));
            std::process::exit(0);
        }
        Ok((Self::new(default_name, args)?, rest))
    }

    /// Starts a node named `default_name` (unless `__node:=` renames it) with parsed ROS
    /// arguments. Opens a DDS participant on `ROS_DOMAIN_ID`. Every parameter it was given
    /// (params files, `-p`) is declared, read-only; [`NodeBuilder`] declares a node's full typed
    /// parameters and which may change at run time.
    pub fn new(default_name: &str, args: RosArgs) -> Result<NodeCtx, NodeError> {
        NodeBuilder::new(default_name, args)?.start()
    }

    /// The parsed arguments of the process, for a [`NodeBuilder`]; `--help`/`-h` (outside
    /// `--ros-args`) prints the usage and exits. Returns the builder and the other arguments
    /// (program name first).
    pub fn builder_from_env(default_name: &str) -> Result<(NodeBuilder, Vec<String>), NodeError> {
        let (args, rest) = RosArgs::parse(std::env::args())?;
        if rest.iter().skip(1).any(|a| a == "--help" || a == "-h") {
            println!("{}", usage(default_name));
            std::process::exit(0);
        }
        Ok((NodeBuilder::new(default_name, args)?, rest))
    }

    /// Starts a node whose parameters are the typed struct `P` (defaults, then params files and
    /// `-p`, read from [`Params::nested`]), every field declared as a ROS 2 parameter
    /// (`grid.resolution_m`), those matching `runtime` (names or `prefix.*`) settable with
    /// `ros2 param set` (see [`NodeCtx::take_param_changes`]), the others refused with a reason.
    /// Returns the node, the parameters and the non-ROS arguments.
    pub fn from_env_typed<P>(default_name: &str, runtime: &[&str]) -> Result<(NodeCtx, P, Vec<String>), NodeError>
    where
        P: serde::Serialize + serde::de::DeserializeOwned + 'static,
    {
        let (mut b, rest) = Self::builder_from_env(default_name)?;
        let params = b.typed::<P>()?;
        b.runtime(runtime);
        Ok((b.start()?, params, rest))
    }

    /// Node name (after `__node:=`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Namespace, `/` or `/a/b`.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// DDS domain.
    pub fn domain_id(&self) -> u16 {
        self.domain_id
    }

    /// The parsed ROS arguments.
    pub fn ros_args(&self) -> &RosArgs {
        &self.args
    }

    /// All parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The parameter changes made with `ros2 param set` (or any `~/set_parameters` client) since
    /// the last call, oldest first; [`NodeCtx::params`] and [`NodeCtx::typed_params`] show them
    /// from now on. Only runtime-settable parameters ever change (see [`NodeBuilder::runtime`]).
    /// A `use_sim_time` change switches [`NodeCtx::now_ns`] too.
    pub fn take_param_changes(&mut self) -> Vec<ParamChange> {
        self.refresh_use_sim_time();
        let changes = match self.live.lock() {
            Ok(mut live) => {
                let changes = std::mem::take(&mut live.changes);
                if !changes.is_empty() {
                    self.params = live.params.clone();
                }
                changes
            }
            Err(_) => Vec::new(),
        };
        for c in &changes {
            tracing::info!(param = %c.name, value = %serde_json::to_string(&c.value).unwrap_or_default(), "parameter changed");
        }
        changes
    }

    /// The typed parameters struct `P` of the current parameters (after runtime changes taken
    /// with [`NodeCtx::take_param_changes`]).
    pub fn typed_params<P: serde::de::DeserializeOwned>(&self) -> Result<P, NodeError> {
        decode_typed(&self.params).map_err(NodeError::Param)
    }

    /// Now, ns since the epoch, in ROS time: the newest `/clock` while the `use_sim_time`
    /// parameter is true (0 before the first, with a warning), else the wall clock. For header
    /// stamps, TF lookups and timeouts.
    pub fn now_ns(&self) -> i64 {
        self.refresh_use_sim_time();
        self.clock.now_ns()
    }

    /// The node's clock, to read ROS time on another thread (a clone; it follows `use_sim_time`
    /// changes whenever [`NodeCtx::now_ns`] or [`NodeCtx::take_param_changes`] runs).
    pub fn clock(&self) -> Clock {
        self.clock.clone()
    }

    fn refresh_use_sim_time(&self) {
        let on = matches!(self.node.get_parameter(USE_SIM_TIME), Some(ParameterValue::Boolean(true)));
        self.clock.set_use_sim_time(on);
    }

    /// A typed parameter or `default`; logs the value used.
    pub fn param<T: serde::de::DeserializeOwned + serde::Serialize>(
        &self,
        name: &str,
        default: T,
    ) -> Result<T, NodeError> {
        let v = self.params.get(name, default)?;
        tracing::debug!(param = name, value = %serde_json::to_string(&v).unwrap_or_default(), "parameter");
        Ok(v)
    }

    /// The request/reply mapping of this node's services and actions
    /// ([`decide_service_mapping`] of the `service_mapping` parameter and `RMW_IMPLEMENTATION`);
    /// logs the choice, and a warning for an rmw it does not know.
    pub fn service_mapping(&self) -> Result<ros2_client::ServiceMapping, NodeError> {
        let param: Option<String> = self.param("service_mapping", None)?;
        let rmw = std::env::var("RMW_IMPLEMENTATION").ok();
        let choice = decide_service_mapping(param.as_deref(), rmw.as_deref())?;
        if let Some(w) = &choice.warning {
            tracing::warn!("{w}");
        }
        tracing::info!(mapping = ?choice.mapping, source = %choice.source, "request/reply mapping");
        Ok(choice.mapping)
    }

    /// The fully qualified topic name after namespace expansion and `-r` remapping.
    pub fn resolve_topic(&self, topic: &str) -> String {
        remap_name(topic, &self.namespace, &self.name, self.args.remaps_for(&self.name))
    }

    fn topic(
        &self,
        topic: &str,
        type_name: MessageTypeName,
        qos: &QosProfile,
    ) -> Result<(String, rustdds::Topic), NodeError> {
        let resolved = self.resolve_topic(topic);
        let name =
            Name::parse(&resolved).map_err(|e| NodeError::Name { name: resolved.clone(), why: format!("{e:?}") })?;
        let t = self.node.create_topic(&name, type_name, qos).map_err(dds("topic"))?;
        Ok((resolved, t))
    }

    /// A publisher of `T` on `topic` (remapped) with `qos` (see [`crate::qos`]).
    pub fn publisher<T: RosMessage>(&mut self, topic: &str, qos: QosProfile) -> Result<Publisher<T>, NodeError> {
        let (resolved, t) = self.topic(topic, message_type_name::<T>()?, &qos)?;
        tracing::debug!(topic = %resolved, ty = T::TYPE_NAME, "publisher");
        self.node.create_publisher::<T>(&t, Some(qos)).map_err(dds("publisher"))
    }

    /// A subscription to `T` on `topic` (remapped) with `qos`.
    pub fn subscription<T: RosMessage + 'static>(
        &mut self,
        topic: &str,
        qos: QosProfile,
    ) -> Result<Subscription<T>, NodeError> {
        let (resolved, t) = self.topic(topic, message_type_name::<T>()?, &qos)?;
        tracing::debug!(topic = %resolved, ty = T::TYPE_NAME, "subscription");
        self.node.create_subscription::<T>(&t, Some(qos)).map_err(dds("subscription"))
    }

    /// The shutdown flag (SIGINT/SIGTERM).
    pub fn shutdown(&self) -> &Shutdown {
        &self.shutdown
    }

    /// The ros2-client context (for raw DDS endpoints, see [`crate::raw`]).
    pub fn context(&self) -> &Context {
        &self.context
    }

    /// The ros2-client node, for services and actions (`create_server`, `create_action_server`;
    /// resolve names with [`NodeCtx::resolve_topic`] first).
    pub fn ros_node(&mut self) -> &mut ros2_client::Node {
        &mut self.node
    }
}

impl Drop for NodeCtx {
    fn drop(&mut self) {
        // The node, spinner and participant are stopped by the fields' drops, in field order
        // (see the struct). Not `stop_spinner()` here: the node's Drop sends the stop too.
        tracing::info!(node = %self.name, "node stopping");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::ServiceMapping::{Basic, Cyclone, Enhanced};

    #[test]
    fn service_mapping_follows_rmw_implementation_unless_the_parameter_says() {
        let m = |param, rmw| decide_service_mapping(param, rmw).unwrap();
        // The rmw's own mapping.
        assert_eq!(m(None, Some("rmw_cyclonedds_cpp")).mapping, Cyclone);
        assert_eq!(m(None, Some("rmw_fastrtps_cpp")).mapping, Enhanced);
        assert_eq!(m(None, Some("rmw_fastrtps_dynamic_cpp")).mapping, Enhanced);
        assert_eq!(m(Some("auto"), Some(" rmw_cyclonedds_cpp ")).mapping, Cyclone);
        assert_eq!(m(Some(""), Some("rmw_cyclonedds_cpp")).source, "RMW_IMPLEMENTATION=rmw_cyclonedds_cpp");
        for known in ["rmw_cyclonedds_cpp", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp"] {
            assert_eq!(m(None, Some(known)).warning, None, "{known}");
        }
        // Unset or empty: Jazzy's default, Fast DDS.
        let d = m(None, None);
        assert_eq!((d.mapping, d.source.as_str(), d.warning.is_none()), (Enhanced, "default", true));
        assert_eq!(m(None, Some("")).mapping, Enhanced);
        // Another rmw: enhanced, with a warning that names it.
        let other = m(None, Some("rmw_connextdds"));
        assert_eq!(other.mapping, Enhanced);
        assert!(other.warning.as_deref().is_some_and(|w| w.contains("rmw_connextdds")), "{other:?}");
        // An explicit parameter wins over the environment, and is checked.
        assert_eq!(m(Some("enhanced"), Some("rmw_cyclonedds_cpp")).mapping, Enhanced);
        assert_eq!(m(Some("basic"), Some("rmw_fastrtps_cpp")).mapping, Basic);
        let p = m(Some("cyclone"), Some("rmw_zenoh_cpp"));
        assert_eq!((p.mapping, p.source.as_str(), p.warning), (Cyclone, "service_mapping parameter", None));
        assert!(matches!(decide_service_mapping(Some("fast"), None), Err(NodeError::ServiceMapping(v)) if v == "fast"));
    }

    fn env(range: Option<&str>, peers: Option<&str>, localhost_only: Option<&str>) -> DiscoveryEnv {
        DiscoveryEnv {
            automatic_discovery_range: range.map(String::from),
            static_peers: peers.map(String::from),
            localhost_only: localhost_only.map(String::from),
        }
    }

    #[test]
    fn discovery_follows_the_jazzy_variables_as_far_as_rustdds_allows() {
        use std::net::{IpAddr, Ipv4Addr};
        let lo = Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        // Unset, empty, SUBNET, SYSTEM_DEFAULT: RustDDS's defaults (every interface).
        for r in [None, Some(""), Some("SUBNET"), Some("SYSTEM_DEFAULT")] {
            let p = decide_discovery(&env(r, None, None));
            assert_eq!((p.only_networks.clone(), p.same_host_loopback, p.warnings.len()), (None, true, 0), "{r:?}");
        }
        assert_eq!(decide_discovery(&env(None, None, None)).range, DiscoveryRange::Subnet);
        assert_eq!(decide_discovery(&env(Some("SYSTEM_DEFAULT"), None, None)).range, DiscoveryRange::SystemDefault);
        // LOCALHOST: loopback only, same-host SPDP on.
        let p = decide_discovery(&env(Some("LOCALHOST"), None, None));
        assert_eq!((p.range, p.only_networks, p.same_host_loopback), (DiscoveryRange::Localhost, lo.clone(), true));
        // OFF: no interface, no same-host announcements.
        let p = decide_discovery(&env(Some("OFF"), None, None));
        assert_eq!((p.range, p.only_networks, p.same_host_loopback), (DiscoveryRange::Off, Some(vec![]), false));
        // Case-sensitive as in rcl: anything else is LOCALHOST, with a warning naming it.
        let p = decide_discovery(&env(Some("localhost"), None, None));
        assert_eq!((p.range, p.only_networks.clone()), (DiscoveryRange::Localhost, lo.clone()));
        assert!(p.warnings.iter().any(|w| w.contains("\"localhost\"")), "{:?}", p.warnings);
        // ROS_STATIC_PEERS: parsed as rcl does, not honoured, said so.
        let p = decide_discovery(&env(Some("LOCALHOST"), Some(";192.168.1.5;; robot2.local ;"), None));
        assert_eq!(p.static_peers, vec!["192.168.1.5", "robot2.local"]);
        assert_eq!(p.only_networks, lo.clone(), "static peers change nothing");
        assert!(
            p.warnings.iter().any(|w| w.contains("192.168.1.5;robot2.local") && w.contains("not be discovered")),
            "{:?}",
            p.warnings
        );
        let p = decide_discovery(&env(None, Some("10.0.0.2"), None));
        assert!(p.warnings.iter().any(|w| w.contains("multicast reaches them")), "{:?}", p.warnings);
        assert!(decide_discovery(&env(None, Some(" ; "), None)).warnings.is_empty());
        // ROS_LOCALHOST_ONLY=1 wins over both, with a deprecation warning; 0 changes nothing.
        let p = decide_discovery(&env(Some("SUBNET"), Some("10.0.0.2"), Some("1")));
        assert_eq!((p.range, p.only_networks), (DiscoveryRange::Localhost, lo));
        assert!(p.warnings.len() == 1 && p.warnings[0].contains("deprecated"), "{:?}", p.warnings);
        assert_eq!(decide_discovery(&env(Some("OFF"), None, Some("0"))).range, DiscoveryRange::Off);
    }
}
