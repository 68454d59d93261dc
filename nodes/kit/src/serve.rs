//! A ROS 2 service server as every serving node uses it (map_server's `~/load_map`,
//! map_builder's `~/save_map`, clip_query's `/o3dsim/query`): created in the node's service
//! mapping (`service_mapping` / `RMW_IMPLEMENTATION`) with reliable QoS, and answered without
//! blocking from the node's loop.

use ros2_client::{Name, Server, ServiceTypeName};
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::node::{NodeCtx, NodeError, Ros};
use crate::qos;

/// A service server of request `Req` and response `Resp` (o3dsim serde types).
pub struct Service<Req, Resp>
where
    Req: Serialize + DeserializeOwned + Clone + std::fmt::Debug + 'static,
    Resp: Serialize + DeserializeOwned + Clone + std::fmt::Debug + 'static,
{
    /// The ros2-client server.
    server: Server<Ros<Req>, Ros<Resp>>,
    /// Resolved service name (for logs).
    name: String,
}

impl<Req, Resp> Service<Req, Resp>
where
    Req: Serialize + DeserializeOwned + Clone + std::fmt::Debug + 'static,
    Resp: Serialize + DeserializeOwned + Clone + std::fmt::Debug + 'static,
{
    /// Serves `name` (resolved in the node's namespace; `~/x` is private to the node) with the
    /// ROS type `package/srv/type_name`.
    pub fn create(ctx: &mut NodeCtx, name: &str, package: &str, type_name: &str) -> Result<Self, NodeError> {
        let mapping = ctx.service_mapping()?;
        let resolved = ctx.resolve_topic(name);
        let parsed =
            Name::parse(&resolved).map_err(|e| NodeError::Name { name: resolved.clone(), why: format!("{e:?}") })?;
        let server = ctx
            .ros_node()
            .create_server::<Ros<Req>, Ros<Resp>>(
                mapping,
                &parsed,
                &ServiceTypeName::new(package, type_name),
                qos::reliable(),
                qos::reliable(),
            )
            .map_err(|e| NodeError::Dds { what: "service server", message: format!("{e:?}") })?;
        tracing::info!(service = %resolved, "service ready");
        Ok(Service { server, name: resolved })
    }

    /// The resolved service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Answers every request waiting now with `answer`; an unreadable request is logged and
    /// left. Returns how many were answered.
    pub fn serve(&self, mut answer: impl FnMut(Req) -> Resp) -> usize {
        let mut answered = 0;
        loop {
            match self.server.receive_request() {
                Ok(Some((id, Ros(req)))) => {
                    if let Err(e) = self.server.send_response(id, Ros(answer(req))) {
                        tracing::warn!(service = %self.name, "response not sent: {e:?}");
                    }
                    answered += 1;
                }
                Ok(None) => return answered,
                Err(e) => {
                    tracing::warn!(service = %self.name, "request unreadable: {e:?}");
                    return answered;
                }
            }
        }
    }
}
