//! The client side of an RTDE connection as a sans-IO state machine.
//!
//! [`ClientSession`] is fed decoded packages and the current time (microseconds on any
//! monotonic clock, passed in as a number) and says what to send next: version negotiation
//! (2, falling back to 1), the controller version, the output recipe (validated against the
//! controller's type answers: `NOT_FOUND` and `IN_USE` are reported by field name, and a type
//! that differs from UR's is refused), the input recipes, START and PAUSE. It owns no socket
//! and reads no clock, so every path, timeouts included, is tested without a network.

// The sans-IO rule, enforced by clippy (see the crate's clippy.toml): no socket, clock or
// sleep in this module.
#![deny(clippy::disallowed_types, clippy::disallowed_methods)]

use std::collections::VecDeque;

use crate::codec::{
    ControllerVersion, DataType, EncodeError, Package, ProtocolVersion, RecipeLayout, TextMessage,
    TypeAnswer, Value, encode_data,
};
use crate::fields;

/// What a session sets up.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionConfig {
    /// Output field names (at least one: a controller refuses START without outputs).
    pub outputs: Vec<String>,
    /// Requested output rate; `None` asks for the controller's maximum (125 or 500 Hz).
    pub frequency_hz: Option<f64>,
    /// Input recipes, each a list of input field names, set up in this order (ids from 1).
    pub inputs: Vec<Vec<String>>,
    /// How long to wait for the reply to each request, in microseconds.
    pub reply_timeout_us: u64,
    /// How long the stream may go silent once started, in microseconds.
    pub data_timeout_us: u64,
}

impl SessionConfig {
    /// A config for `outputs` at `frequency_hz` with no inputs and timeouts of 1 s (replies)
    /// and 100 ms (data; 50 periods at 500 Hz).
    pub fn new(outputs: &[&str], frequency_hz: Option<f64>) -> SessionConfig {
        SessionConfig {
            outputs: outputs.iter().map(|s| (*s).to_owned()).collect(),
            frequency_hz,
            inputs: Vec::new(),
            reply_timeout_us: 1_000_000,
            data_timeout_us: 100_000,
        }
    }

    /// Adds an input recipe.
    pub fn with_inputs(mut self, inputs: &[&str]) -> SessionConfig {
        self.inputs.push(inputs.iter().map(|s| (*s).to_owned()).collect());
        self
    }
}

/// Where the session is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Not started: call [`ClientSession::begin`].
    Idle,
    /// Waiting for the `V` reply.
    Negotiating,
    /// Waiting for the `v` reply.
    ControllerVersion,
    /// Waiting for the `O` reply.
    Outputs,
    /// Waiting for the `I` reply of the recipe with this index.
    Inputs(usize),
    /// Waiting for the `S` reply.
    Starting,
    /// Streaming.
    Started,
    /// Waiting for the `P` reply.
    Pausing,
    /// Set up and paused; START may be sent again.
    Paused,
    /// A setup step failed; the connection is unusable.
    Failed,
}

impl Phase {
    fn waiting_for(self) -> &'static str {
        match self {
            Phase::Negotiating => "the protocol version reply",
            Phase::ControllerVersion => "the controller version",
            Phase::Outputs => "the output recipe reply",
            Phase::Inputs(_) => "an input recipe reply",
            Phase::Starting => "the START reply",
            Phase::Pausing => "the PAUSE reply",
            Phase::Started => "a data package",
            Phase::Idle | Phase::Paused | Phase::Failed => "nothing",
        }
    }
}

/// The output recipe the controller accepted.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutputRecipe {
    /// The recipe id (`None` under protocol 1).
    pub id: Option<u8>,
    /// The field names, in order.
    pub names: Vec<String>,
    /// The layout of one sample.
    pub layout: RecipeLayout,
}

impl OutputRecipe {
    /// The position of a field in the recipe.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

/// An input recipe the controller accepted.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputRecipe {
    /// The id to put in front of its data packages.
    pub id: u8,
    /// The field names, in order.
    pub names: Vec<String>,
    /// The field types, in order.
    pub types: Vec<DataType>,
}

/// What handling a package produced, besides replies to send.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// Setup finished and the stream started (also after a resume).
    Started,
    /// The stream is paused.
    Paused,
    /// The controller sent a text message.
    Text(TextMessage),
    /// An output sample of the recipe arrived (check it with [`ClientSession::check_sample`]).
    Sample,
}

/// A setup step that failed, or a protocol violation by the controller.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The config has no output fields; START would be refused.
    #[error("the session has no output fields: a controller refuses START without an output recipe")]
    NoOutputs,
    /// The controller refused protocol 2 and protocol 1.
    #[error("the controller refused RTDE protocol versions 2 and 1")]
    VersionRefused,
    /// The requested rate is above the controller's loop rate.
    #[error("output frequency {requested_hz} Hz is above the {max_hz} Hz of controller {controller}")]
    FrequencyTooHigh {
        /// What the config asked for.
        requested_hz: f64,
        /// The controller's limit.
        max_hz: f64,
        /// The controller version.
        controller: ControllerVersion,
    },
    /// Output fields the controller does not have.
    #[error("the controller has no output field named {}", .fields.join(", "))]
    OutputsNotFound {
        /// The names answered `NOT_FOUND`.
        fields: Vec<String>,
    },
    /// A field whose answered type differs from UR's.
    #[error("the controller answered {got} for {field}, UR's type is {expected}")]
    TypeMismatch {
        /// The field.
        field: String,
        /// UR's type.
        expected: DataType,
        /// The answered type.
        got: DataType,
    },
    /// Input fields the controller does not have.
    #[error("input recipe {recipe}: the controller has no input field named {}", .fields.join(", "))]
    InputsNotFound {
        /// The recipe's position in the config (from 0).
        recipe: usize,
        /// The names answered `NOT_FOUND`.
        fields: Vec<String>,
    },
    /// Input fields owned by another client or a fieldbus adapter.
    #[error(
        "input recipe {recipe}: {} already in use (another RTDE client, or an EtherNet/IP, PROFINET or MODBUS adapter)",
        .fields.join(", ")
    )]
    InputsInUse {
        /// The recipe's position in the config.
        recipe: usize,
        /// The names answered `IN_USE`.
        fields: Vec<String>,
    },
    /// A reply with a different number of types than fields requested.
    #[error("{what}: {got} types answered for {expected} fields")]
    TypeCount {
        /// Which reply.
        what: &'static str,
        /// Fields requested.
        expected: usize,
        /// Types answered.
        got: usize,
    },
    /// The controller refused START.
    #[error("the controller refused START")]
    StartRefused,
    /// The controller refused PAUSE.
    #[error("the controller refused PAUSE")]
    PauseRefused,
    /// A package that does not fit the phase.
    #[error("unexpected package '{kind}' while waiting for {waiting_for}")]
    Unexpected {
        /// Its type letter.
        kind: char,
        /// What the session was waiting for.
        waiting_for: &'static str,
    },
    /// No reply within the configured time.
    #[error("no reply within {after_us} µs while waiting for {waiting_for}")]
    Timeout {
        /// What the session was waiting for.
        waiting_for: &'static str,
        /// The timeout.
        after_us: u64,
    },
    /// A sample of the wrong recipe or length.
    #[error("bad sample: {0}")]
    BadSample(String),
    /// An input recipe index out of range.
    #[error("there is no input recipe {index} (the session has {count})")]
    NoSuchInputRecipe {
        /// The index asked for.
        index: usize,
        /// How many there are.
        count: usize,
    },
    /// Values that do not fit an input recipe.
    #[error("input values: {0}")]
    InputValues(#[from] EncodeError),
    /// An operation that needs a set-up session.
    #[error("the session is {phase:?}; {what} needs a set-up session")]
    NotReady {
        /// The current phase.
        phase: Phase,
        /// The operation.
        what: &'static str,
    },
}

/// The client side of one RTDE connection.
#[derive(Clone, Debug)]
pub struct ClientSession {
    cfg: SessionConfig,
    phase: Phase,
    version: ProtocolVersion,
    controller: Option<ControllerVersion>,
    output: Option<OutputRecipe>,
    inputs: Vec<InputRecipe>,
    outbox: VecDeque<Package>,
    deadline_us: Option<u64>,
    tried_v1: bool,
}

impl ClientSession {
    /// A session for `cfg`; nothing is sent until [`ClientSession::begin`].
    pub fn new(cfg: SessionConfig) -> Result<ClientSession, SessionError> {
        if cfg.outputs.is_empty() {
            return Err(SessionError::NoOutputs);
        }
        Ok(ClientSession {
            cfg,
            phase: Phase::Idle,
            version: ProtocolVersion::V1,
            controller: None,
            output: None,
            inputs: Vec::new(),
            outbox: VecDeque::new(),
            deadline_us: None,
            tried_v1: false,
        })
    }

    /// Starts the handshake at time `now_us`: asks for protocol 2.
    pub fn begin(&mut self, now_us: u64) {
        self.version = ProtocolVersion::V1;
        self.controller = None;
        self.output = None;
        self.inputs.clear();
        self.outbox.clear();
        self.tried_v1 = false;
        self.send(Package::RequestProtocolVersion { version: 2 }, Phase::Negotiating, now_us);
    }

    fn send(&mut self, pkg: Package, phase: Phase, now_us: u64) {
        self.outbox.push_back(pkg);
        self.phase = phase;
        self.deadline_us = Some(now_us.saturating_add(self.cfg.reply_timeout_us));
    }

    /// The next package to write, if any.
    pub fn poll_transmit(&mut self) -> Option<Package> {
        self.outbox.pop_front()
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The config.
    pub fn config(&self) -> &SessionConfig {
        &self.cfg
    }

    /// The protocol in force.
    pub fn version(&self) -> ProtocolVersion {
        self.version
    }

    /// The controller version, once answered.
    pub fn controller(&self) -> Option<ControllerVersion> {
        self.controller
    }

    /// The output recipe, once accepted.
    pub fn output(&self) -> Option<&OutputRecipe> {
        self.output.as_ref()
    }

    /// The accepted input recipes, in config order.
    pub fn inputs(&self) -> &[InputRecipe] {
        &self.inputs
    }

    /// Whether the stream is running.
    pub fn is_started(&self) -> bool {
        self.phase == Phase::Started
    }

    /// When the session gives up waiting (a reply, or data once started).
    pub fn deadline_us(&self) -> Option<u64> {
        self.deadline_us
    }

    /// Fails the session if its deadline has passed.
    pub fn handle_timeout(&mut self, now_us: u64) -> Result<(), SessionError> {
        match self.deadline_us {
            Some(d) if now_us > d => {
                let after_us = if self.phase == Phase::Started {
                    self.cfg.data_timeout_us
                } else {
                    self.cfg.reply_timeout_us
                };
                let waiting_for = self.phase.waiting_for();
                self.phase = Phase::Failed;
                Err(SessionError::Timeout { waiting_for, after_us })
            }
            _ => Ok(()),
        }
    }

    fn fail(&mut self, e: SessionError) -> Result<Option<Event>, SessionError> {
        self.phase = Phase::Failed;
        self.deadline_us = None;
        Err(e)
    }

    fn unexpected(&mut self, pkg: &Package) -> Result<Option<Event>, SessionError> {
        let e =
            SessionError::Unexpected { kind: char::from(pkg.kind()), waiting_for: self.phase.waiting_for() };
        self.fail(e)
    }

    /// Handles one package from the controller at `now_us`.
    pub fn handle(&mut self, pkg: Package, now_us: u64) -> Result<Option<Event>, SessionError> {
        if let Package::TextMessage(m) = pkg {
            return Ok(Some(Event::Text(m)));
        }
        match (self.phase, pkg) {
            (Phase::Negotiating, Package::ProtocolVersionReply { accepted: true }) => {
                self.version = if self.tried_v1 { ProtocolVersion::V1 } else { ProtocolVersion::V2 };
                self.send(Package::GetUrcontrolVersion, Phase::ControllerVersion, now_us);
                Ok(None)
            }
            (Phase::Negotiating, Package::ProtocolVersionReply { accepted: false }) => {
                if self.tried_v1 {
                    return self.fail(SessionError::VersionRefused);
                }
                // UR's own client library retries with protocol 1.
                self.tried_v1 = true;
                self.send(Package::RequestProtocolVersion { version: 1 }, Phase::Negotiating, now_us);
                Ok(None)
            }
            (Phase::ControllerVersion, Package::UrcontrolVersion(v)) => {
                self.controller = Some(v);
                let max_hz = v.max_frequency_hz();
                let requested_hz = self.cfg.frequency_hz.unwrap_or(max_hz);
                if !(requested_hz > 0.0 && requested_hz <= max_hz) {
                    return self.fail(SessionError::FrequencyTooHigh { requested_hz, max_hz, controller: v });
                }
                let frequency_hz = (self.version == ProtocolVersion::V2).then_some(requested_hz);
                let names = self.cfg.outputs.clone();
                self.send(Package::SetupOutputs { frequency_hz, names }, Phase::Outputs, now_us);
                Ok(None)
            }
            (Phase::Outputs, Package::SetupOutputsReply { recipe_id, types }) => {
                let types = match self.check_types("output recipe reply", None, &self.cfg.outputs, &types) {
                    Ok(t) => t,
                    Err(e) => return self.fail(e),
                };
                let layout = match RecipeLayout::new(&types) {
                    Ok(l) => l,
                    Err(e) => return self.fail(SessionError::BadSample(e.to_string())),
                };
                self.output = Some(OutputRecipe { id: recipe_id, names: self.cfg.outputs.clone(), layout });
                self.next_input(0, now_us);
                Ok(None)
            }
            (Phase::Inputs(i), Package::SetupInputsReply { recipe_id, types }) => {
                let names = self.cfg.inputs[i].clone();
                let types = match self.check_types("input recipe reply", Some(i), &names, &types) {
                    Ok(t) => t,
                    Err(e) => return self.fail(e),
                };
                self.inputs.push(InputRecipe { id: recipe_id, names, types });
                self.next_input(i + 1, now_us);
                Ok(None)
            }
            (Phase::Starting, Package::StartReply { accepted }) => {
                if !accepted {
                    return self.fail(SessionError::StartRefused);
                }
                self.phase = Phase::Started;
                self.deadline_us = Some(now_us.saturating_add(self.cfg.data_timeout_us));
                Ok(Some(Event::Started))
            }
            (Phase::Pausing, Package::PauseReply { accepted }) => {
                if !accepted {
                    return self.fail(SessionError::PauseRefused);
                }
                self.phase = Phase::Paused;
                self.deadline_us = None;
                Ok(Some(Event::Paused))
            }
            // Samples already in flight when PAUSE was sent are harmless.
            (Phase::Started | Phase::Pausing, Package::Data { recipe_id, payload }) => {
                self.check_sample(recipe_id, &payload, now_us)?;
                Ok(Some(Event::Sample))
            }
            (_, pkg) => self.unexpected(&pkg),
        }
    }

    fn next_input(&mut self, i: usize, now_us: u64) {
        if let Some(names) = self.cfg.inputs.get(i) {
            let names = names.clone();
            self.send(Package::SetupInputs { names }, Phase::Inputs(i), now_us);
        } else {
            self.send(Package::Start, Phase::Starting, now_us);
        }
    }

    fn check_types(
        &self,
        what: &'static str,
        input_recipe: Option<usize>,
        names: &[String],
        types: &[TypeAnswer],
    ) -> Result<Vec<DataType>, SessionError> {
        if names.len() != types.len() {
            return Err(SessionError::TypeCount { what, expected: names.len(), got: types.len() });
        }
        let pick = |want: TypeAnswer| -> Vec<String> {
            names.iter().zip(types).filter(|(_, t)| **t == want).map(|(n, _)| n.clone()).collect()
        };
        let not_found = pick(TypeAnswer::NotFound);
        let in_use = pick(TypeAnswer::InUse);
        match input_recipe {
            None if !not_found.is_empty() => return Err(SessionError::OutputsNotFound { fields: not_found }),
            None if !in_use.is_empty() => return Err(SessionError::OutputsNotFound { fields: in_use }),
            Some(recipe) if !in_use.is_empty() => {
                return Err(SessionError::InputsInUse { recipe, fields: in_use });
            }
            Some(recipe) if !not_found.is_empty() => {
                return Err(SessionError::InputsNotFound { recipe, fields: not_found });
            }
            _ => {}
        }
        let mut out = Vec::with_capacity(types.len());
        for (name, t) in names.iter().zip(types) {
            let TypeAnswer::Type(got) = *t else { continue };
            let ours =
                if input_recipe.is_some() { fields::input_type(name) } else { fields::output_type(name) };
            if let Some(expected) = ours
                && expected != got
            {
                return Err(SessionError::TypeMismatch { field: name.clone(), expected, got });
            }
            out.push(got);
        }
        Ok(out)
    }

    /// Checks an output sample (recipe id and length) and moves the data deadline on. This is
    /// what a reader calls for data packages it decoded without copying (see
    /// [`crate::codec::peek`]).
    pub fn check_sample(
        &mut self,
        recipe_id: Option<u8>,
        payload: &[u8],
        now_us: u64,
    ) -> Result<(), SessionError> {
        let Some(out) = &self.output else {
            return Err(SessionError::NotReady { phase: self.phase, what: "a sample" });
        };
        if recipe_id != out.id {
            return Err(SessionError::BadSample(format!(
                "recipe id {recipe_id:?}, the output recipe is {:?}",
                out.id
            )));
        }
        out.layout.check(payload).map_err(|e| SessionError::BadSample(e.to_string()))?;
        if self.phase == Phase::Started {
            self.deadline_us = Some(now_us.saturating_add(self.cfg.data_timeout_us));
        }
        Ok(())
    }

    /// Queues PAUSE.
    pub fn pause(&mut self, now_us: u64) -> Result<(), SessionError> {
        if self.phase != Phase::Started {
            return Err(SessionError::NotReady { phase: self.phase, what: "PAUSE" });
        }
        self.send(Package::Pause, Phase::Pausing, now_us);
        Ok(())
    }

    /// Queues START after a pause.
    pub fn resume(&mut self, now_us: u64) -> Result<(), SessionError> {
        if self.phase != Phase::Paused {
            return Err(SessionError::NotReady { phase: self.phase, what: "START" });
        }
        self.send(Package::Start, Phase::Starting, now_us);
        Ok(())
    }

    /// Appends the data package that writes `values` through input recipe `index`.
    ///
    /// Inputs may be written before START (the controller applies them either way), so this
    /// only needs the recipe to have been accepted.
    pub fn encode_input(
        &self,
        index: usize,
        values: &[Value],
        out: &mut Vec<u8>,
    ) -> Result<usize, SessionError> {
        let recipe = self
            .inputs
            .get(index)
            .ok_or(SessionError::NoSuchInputRecipe { index, count: self.inputs.len() })?;
        Ok(encode_data(Some(recipe.id), &recipe.types, values, out)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::DataType::{Double, Int32, Uint32, Vector6d};

    fn v5() -> Package {
        Package::UrcontrolVersion(ControllerVersion { major: 5, minor: 11, bugfix: 0, build: 0 })
    }

    fn answers(t: &[DataType]) -> Vec<TypeAnswer> {
        t.iter().map(|&t| TypeAnswer::Type(t)).collect()
    }

    /// Drives a session through `script`: each entry is (what the session must send next,
    /// what the controller answers).
    fn run(s: &mut ClientSession, script: Vec<(Package, Package)>) -> Result<Option<Event>, SessionError> {
        let mut last = Ok(None);
        for (i, (expect, reply)) in script.into_iter().enumerate() {
            assert_eq!(s.poll_transmit().as_ref(), Some(&expect), "step {i}");
            assert_eq!(s.poll_transmit(), None, "one request at a time");
            last = s.handle(reply, 10 * i as u64);
            last.as_ref().map_err(Clone::clone)?;
        }
        last
    }

    fn outputs_req(freq: Option<f64>) -> Package {
        Package::SetupOutputs { frequency_hz: freq, names: vec!["timestamp".into(), "actual_q".into()] }
    }

    #[test]
    fn full_handshake_with_one_input_recipe() {
        let cfg = SessionConfig::new(&["timestamp", "actual_q"], Some(500.0))
            .with_inputs(&["input_int_register_24"]);
        let mut s = ClientSession::new(cfg).unwrap();
        s.begin(0);
        let ev = run(
            &mut s,
            vec![
                (
                    Package::RequestProtocolVersion { version: 2 },
                    Package::ProtocolVersionReply { accepted: true },
                ),
                (Package::GetUrcontrolVersion, v5()),
                (
                    outputs_req(Some(500.0)),
                    Package::SetupOutputsReply { recipe_id: Some(1), types: answers(&[Double, Vector6d]) },
                ),
                (
                    Package::SetupInputs { names: vec!["input_int_register_24".into()] },
                    Package::SetupInputsReply { recipe_id: 1, types: answers(&[Int32]) },
                ),
                (Package::Start, Package::StartReply { accepted: true }),
            ],
        );
        assert_eq!(ev, Ok(Some(Event::Started)));
        assert!(s.is_started());
        assert_eq!(s.version(), ProtocolVersion::V2);
        assert_eq!(s.output().unwrap().layout.payload_len(), 56);
        let mut out = Vec::new();
        s.encode_input(0, &[Value::Int32(7)], &mut out).unwrap();
        assert_eq!(out, vec![0, 8, b'U', 1, 0, 0, 0, 7]);
        assert!(matches!(
            s.encode_input(1, &[], &mut out),
            Err(SessionError::NoSuchInputRecipe { index: 1, .. })
        ));
        // Samples keep the data deadline moving; a wrong length is refused.
        s.check_sample(Some(1), &[0; 56], 1_000).unwrap();
        assert_eq!(s.deadline_us(), Some(101_000));
        assert!(s.check_sample(Some(1), &[0; 55], 1_000).is_err());
        assert!(s.check_sample(Some(2), &[0; 56], 1_000).is_err());
        s.pause(2_000).unwrap();
        assert_eq!(s.poll_transmit(), Some(Package::Pause));
        assert_eq!(s.handle(Package::PauseReply { accepted: true }, 2_001), Ok(Some(Event::Paused)));
        s.resume(3_000).unwrap();
        assert_eq!(s.poll_transmit(), Some(Package::Start));
        assert_eq!(s.handle(Package::StartReply { accepted: true }, 3_001), Ok(Some(Event::Started)));
    }

    #[test]
    fn falls_back_to_protocol_one() {
        let mut s = ClientSession::new(SessionConfig::new(&["timestamp", "actual_q"], None)).unwrap();
        s.begin(0);
        let ev = run(
            &mut s,
            vec![
                (
                    Package::RequestProtocolVersion { version: 2 },
                    Package::ProtocolVersionReply { accepted: false },
                ),
                (
                    Package::RequestProtocolVersion { version: 1 },
                    Package::ProtocolVersionReply { accepted: true },
                ),
                (Package::GetUrcontrolVersion, v5()),
                (
                    outputs_req(None),
                    Package::SetupOutputsReply { recipe_id: None, types: answers(&[Double, Vector6d]) },
                ),
                (Package::Start, Package::StartReply { accepted: true }),
            ],
        );
        assert_eq!(ev, Ok(Some(Event::Started)));
        assert_eq!(s.version(), ProtocolVersion::V1);
        s.check_sample(None, &[0; 56], 5).unwrap();
    }

    #[test]
    fn refusals_are_reported_by_field_name() {
        let cfg = SessionConfig::new(&["timestamp", "bogus", "actual_q", "nope"], Some(125.0));
        let mut s = ClientSession::new(cfg).unwrap();
        s.begin(0);
        let err = run(
            &mut s,
            vec![
                (
                    Package::RequestProtocolVersion { version: 2 },
                    Package::ProtocolVersionReply { accepted: true },
                ),
                (Package::GetUrcontrolVersion, v5()),
                (
                    Package::SetupOutputs {
                        frequency_hz: Some(125.0),
                        names: ["timestamp", "bogus", "actual_q", "nope"].map(String::from).to_vec(),
                    },
                    Package::SetupOutputsReply {
                        recipe_id: Some(1),
                        types: vec![
                            TypeAnswer::Type(Double),
                            TypeAnswer::NotFound,
                            TypeAnswer::Type(Vector6d),
                            TypeAnswer::NotFound,
                        ],
                    },
                ),
            ],
        )
        .unwrap_err();
        assert_eq!(err, SessionError::OutputsNotFound { fields: vec!["bogus".into(), "nope".into()] });
        assert!(err.to_string().contains("bogus, nope"));
        assert_eq!(s.phase(), Phase::Failed);

        let cfg = SessionConfig::new(&["timestamp"], Some(125.0))
            .with_inputs(&["input_int_register_0"])
            .with_inputs(&["input_int_register_24", "input_double_register_24"]);
        let mut s = ClientSession::new(cfg).unwrap();
        s.begin(0);
        let err = run(
            &mut s,
            vec![
                (
                    Package::RequestProtocolVersion { version: 2 },
                    Package::ProtocolVersionReply { accepted: true },
                ),
                (Package::GetUrcontrolVersion, v5()),
                (
                    Package::SetupOutputs { frequency_hz: Some(125.0), names: vec!["timestamp".into()] },
                    Package::SetupOutputsReply { recipe_id: Some(1), types: answers(&[Double]) },
                ),
                (
                    Package::SetupInputs { names: vec!["input_int_register_0".into()] },
                    Package::SetupInputsReply { recipe_id: 1, types: answers(&[Int32]) },
                ),
                (
                    Package::SetupInputs {
                        names: vec!["input_int_register_24".into(), "input_double_register_24".into()],
                    },
                    Package::SetupInputsReply {
                        recipe_id: 0,
                        types: vec![TypeAnswer::Type(Int32), TypeAnswer::InUse],
                    },
                ),
            ],
        )
        .unwrap_err();
        assert_eq!(
            err,
            SessionError::InputsInUse { recipe: 1, fields: vec!["input_double_register_24".into()] }
        );
    }

    #[test]
    fn a_type_that_differs_from_urs_is_refused() {
        let mut s = ClientSession::new(SessionConfig::new(&["runtime_state"], Some(10.0))).unwrap();
        s.begin(0);
        let err = run(
            &mut s,
            vec![
                (
                    Package::RequestProtocolVersion { version: 2 },
                    Package::ProtocolVersionReply { accepted: true },
                ),
                (Package::GetUrcontrolVersion, v5()),
                (
                    Package::SetupOutputs { frequency_hz: Some(10.0), names: vec!["runtime_state".into()] },
                    Package::SetupOutputsReply { recipe_id: Some(1), types: answers(&[Int32]) },
                ),
            ],
        )
        .unwrap_err();
        assert_eq!(
            err,
            SessionError::TypeMismatch { field: "runtime_state".into(), expected: Uint32, got: Int32 }
        );
    }

    #[test]
    fn frequency_is_checked_against_the_controller() {
        let mut s = ClientSession::new(SessionConfig::new(&["timestamp"], Some(500.0))).unwrap();
        s.begin(0);
        let cb3 = Package::UrcontrolVersion(ControllerVersion { major: 3, minor: 15, bugfix: 7, build: 0 });
        let err = run(
            &mut s,
            vec![
                (
                    Package::RequestProtocolVersion { version: 2 },
                    Package::ProtocolVersionReply { accepted: true },
                ),
                (Package::GetUrcontrolVersion, cb3),
            ],
        )
        .unwrap_err();
        assert!(matches!(err, SessionError::FrequencyTooHigh { max_hz: 125.0, .. }), "{err}");
    }

    #[test]
    fn timeouts_and_unexpected_packages() {
        let mut s = ClientSession::new(SessionConfig::new(&["timestamp"], None)).unwrap();
        s.begin(100);
        assert_eq!(s.handle_timeout(1_000_100), Ok(()));
        assert_eq!(
            s.handle_timeout(1_000_101),
            Err(SessionError::Timeout { waiting_for: "the protocol version reply", after_us: 1_000_000 })
        );
        let mut s = ClientSession::new(SessionConfig::new(&["timestamp"], None)).unwrap();
        s.begin(0);
        let _ = s.poll_transmit();
        assert!(matches!(
            s.handle(Package::StartReply { accepted: true }, 1),
            Err(SessionError::Unexpected { kind: 'S', .. })
        ));
        // Text messages are passed up in any phase.
        let mut s = ClientSession::new(SessionConfig::new(&["timestamp"], None)).unwrap();
        s.begin(0);
        let m = TextMessage::V1 { level: 3, text: "hi".into() };
        assert_eq!(s.handle(Package::TextMessage(m.clone()), 1), Ok(Some(Event::Text(m))));
        assert!(ClientSession::new(SessionConfig::new(&[], None)).is_err());
    }
}
