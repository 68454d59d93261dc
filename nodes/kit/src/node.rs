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

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use o3dsim_msgs::RosMessage;
use ros2_client::qos::QosProfile;
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions};

use crate::params::{normalize_namespace, remap_name, ParamError, Params, RosArgs};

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
    #[error("service_mapping {0:?} is not enhanced, cyclone or basic")]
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

/// A running ROS 2 node: parameters, remapping, endpoints, shutdown.
pub struct NodeCtx {
    name: String,
    namespace: String,
    args: RosArgs,
    params: Params,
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
    /// arguments. Opens a DDS participant on `ROS_DOMAIN_ID`.
    pub fn new(default_name: &str, args: RosArgs) -> Result<NodeCtx, NodeError> {
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_string());
        let namespace = normalize_namespace(args.namespace.as_deref().unwrap_or("/"));
        let params = Params::load(&args, &namespace, &name)?;
        let domain_id = domain_id_from_env()?;
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(dds("participant"))?;
        let node_name =
            NodeName::new(&namespace, &name).map_err(|e| NodeError::Name { name: format!("{namespace}/{name}"), why: format!("{e:?}") })?;
        let mut node = context.new_node(node_name, NodeOptions::new().enable_rosout(true)).map_err(dds("node"))?;
        let spinner = SpinnerThread::start(&mut node);
        tracing::info!(node = %format!("{}/{}", namespace.trim_end_matches('/'), name), domain_id, "node started");
        let shutdown = Shutdown::install();
        Ok(NodeCtx { name, namespace, args, params, node, _spinner: spinner, context, shutdown, domain_id })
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

    /// A typed parameter or `default`; logs the value used.
    pub fn param<T: serde::de::DeserializeOwned + serde::Serialize>(&self, name: &str, default: T) -> Result<T, NodeError> {
        let v = self.params.get(name, default)?;
        tracing::debug!(param = name, value = %serde_json::to_string(&v).unwrap_or_default(), "parameter");
        Ok(v)
    }

    /// The fully qualified topic name after namespace expansion and `-r` remapping.
    pub fn resolve_topic(&self, topic: &str) -> String {
        remap_name(topic, &self.namespace, &self.name, self.args.remaps_for(&self.name))
    }

    fn topic(&self, topic: &str, type_name: MessageTypeName, qos: &QosProfile) -> Result<(String, rustdds::Topic), NodeError> {
        let resolved = self.resolve_topic(topic);
        let name = Name::parse(&resolved).map_err(|e| NodeError::Name { name: resolved.clone(), why: format!("{e:?}") })?;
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
    pub fn subscription<T: RosMessage + 'static>(&mut self, topic: &str, qos: QosProfile) -> Result<Subscription<T>, NodeError> {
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
