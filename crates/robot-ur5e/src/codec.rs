//! The RTDE wire format, protocol versions 1 and 2: bytes in, packages out, and back.
//!
//! Every package is a 3-byte header (a big-endian `u16` size that counts the header, then a
//! `u8` type letter) followed by its payload. The meaning of a payload depends on who sent it
//! (a `V` request carries a `u16`, its reply a `u8`) and on the negotiated protocol version
//! (protocol 2 adds the output frequency, the output recipe id and the structured text
//! message), so decoding takes a [`Context`]. Layouts and their sources: `docs/rtde.md`.
//!
//! This module does no IO and reads no clock: it never names the socket or time modules of
//! the standard library (a test greps this file for them), so it can be fuzzed and tested on
//! byte literals alone. Decoding never panics and allocates at most in proportion to the
//! input it was given (one package is at most 65 535 bytes).

// The sans-IO rule, enforced by clippy (see the crate's clippy.toml): no socket, clock or
// sleep in this module.
#![deny(clippy::disallowed_types, clippy::disallowed_methods)]

use std::fmt;

/// Bytes of the package header: `u16` size (header included) and `u8` type.
pub const HEADER_LEN: usize = 3;
/// The largest package the 16-bit size field can describe.
pub const MAX_PACKAGE_LEN: usize = u16::MAX as usize;

/// Which side of the connection wrote the bytes being decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Sender {
    /// The client (driver): requests and input data.
    Client,
    /// The controller: replies, output data and its text messages.
    Server,
}

/// The negotiated RTDE protocol version.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ProtocolVersion {
    /// Protocol 1: no output frequency, no recipe ids on outputs, flat text messages.
    V1 = 1,
    /// Protocol 2, what every current client asks for first.
    V2 = 2,
}

impl ProtocolVersion {
    /// The number sent in a `V` request.
    pub fn number(self) -> u16 {
        self as u16
    }

    /// The version of a `V` request's number, `None` for anything but 1 and 2.
    pub fn from_number(n: u16) -> Option<ProtocolVersion> {
        match n {
            1 => Some(ProtocolVersion::V1),
            2 => Some(ProtocolVersion::V2),
            _ => None,
        }
    }
}

/// What the decoder needs to know besides the bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Context {
    /// Who wrote the bytes.
    pub sender: Sender,
    /// The protocol in force (protocol 1 until a `V` request for 2 was accepted).
    pub version: ProtocolVersion,
}

impl Context {
    /// Bytes written by a client under `version`.
    pub fn client(version: ProtocolVersion) -> Context {
        Context { sender: Sender::Client, version }
    }

    /// Bytes written by a controller under `version`.
    pub fn server(version: ProtocolVersion) -> Context {
        Context { sender: Sender::Server, version }
    }
}

/// The package type letters of the header.
pub mod kind {
    /// REQUEST_PROTOCOL_VERSION.
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    /// GET_URCONTROL_VERSION.
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    /// TEXT_MESSAGE.
    pub const TEXT_MESSAGE: u8 = b'M';
    /// DATA_PACKAGE.
    pub const DATA_PACKAGE: u8 = b'U';
    /// CONTROL_PACKAGE_SETUP_OUTPUTS.
    pub const SETUP_OUTPUTS: u8 = b'O';
    /// CONTROL_PACKAGE_SETUP_INPUTS.
    pub const SETUP_INPUTS: u8 = b'I';
    /// CONTROL_PACKAGE_START.
    pub const START: u8 = b'S';
    /// CONTROL_PACKAGE_PAUSE.
    pub const PAUSE: u8 = b'P';
}

/// An RTDE data type as named in the controller's type lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DataType {
    /// `BOOL`, one byte 0/1.
    Bool,
    /// `UINT8`.
    Uint8,
    /// `UINT32`.
    Uint32,
    /// `UINT64`.
    Uint64,
    /// `INT32`.
    Int32,
    /// `DOUBLE`, IEEE-754 binary64.
    Double,
    /// `VECTOR3D`: three doubles.
    Vector3d,
    /// `VECTOR6D`: six doubles (poses: x, y, z in m, then an axis-angle rotation in rad).
    Vector6d,
    /// `VECTOR6INT32`.
    Vector6Int32,
    /// `VECTOR6UINT32`.
    Vector6Uint32,
    /// `STRING`: appears only inside control packages, never as a data field (it has no
    /// length prefix there), so [`decode_values`] refuses it.
    String,
}

impl DataType {
    /// Every type, in the order of the protocol reference's table.
    pub const ALL: [DataType; 11] = [
        DataType::Bool,
        DataType::Uint8,
        DataType::Uint32,
        DataType::Uint64,
        DataType::Int32,
        DataType::Double,
        DataType::Vector3d,
        DataType::Vector6d,
        DataType::Vector6Int32,
        DataType::Vector6Uint32,
        DataType::String,
    ];

    /// The name the controller uses in type lists.
    pub fn name(self) -> &'static str {
        match self {
            DataType::Bool => "BOOL",
            DataType::Uint8 => "UINT8",
            DataType::Uint32 => "UINT32",
            DataType::Uint64 => "UINT64",
            DataType::Int32 => "INT32",
            DataType::Double => "DOUBLE",
            DataType::Vector3d => "VECTOR3D",
            DataType::Vector6d => "VECTOR6D",
            DataType::Vector6Int32 => "VECTOR6INT32",
            DataType::Vector6Uint32 => "VECTOR6UINT32",
            DataType::String => "STRING",
        }
    }

    /// The type of a name, `None` for anything else (the status words included).
    pub fn from_name(name: &str) -> Option<DataType> {
        DataType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Bytes of one value in a data package; `None` for `STRING`.
    pub fn size(self) -> Option<usize> {
        Some(match self {
            DataType::Bool | DataType::Uint8 => 1,
            DataType::Uint32 | DataType::Int32 => 4,
            DataType::Uint64 | DataType::Double => 8,
            DataType::Vector3d | DataType::Vector6Int32 | DataType::Vector6Uint32 => 24,
            DataType::Vector6d => 48,
            DataType::String => return None,
        })
    }
}

impl fmt::Display for DataType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One entry of a setup reply's type list: a type, or one of the two status words.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TypeAnswer {
    /// The field exists and has this type.
    Type(DataType),
    /// `NOT_FOUND`: the controller has no field of that name.
    NotFound,
    /// `IN_USE`: an input field owned by another client or a fieldbus adapter.
    InUse,
}

impl TypeAnswer {
    /// The word in the type list.
    pub fn name(self) -> &'static str {
        match self {
            TypeAnswer::Type(t) => t.name(),
            TypeAnswer::NotFound => "NOT_FOUND",
            TypeAnswer::InUse => "IN_USE",
        }
    }

    /// The answer of a word, `None` if it is neither a type nor a status word.
    pub fn from_name(name: &str) -> Option<TypeAnswer> {
        match name {
            "NOT_FOUND" => Some(TypeAnswer::NotFound),
            "IN_USE" => Some(TypeAnswer::InUse),
            _ => DataType::from_name(name).map(TypeAnswer::Type),
        }
    }
}

/// The controller software version of a `v` reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ControllerVersion {
    /// 3 for CB3, 5 for e-Series.
    pub major: u32,
    /// Minor version.
    pub minor: u32,
    /// Bugfix version.
    pub bugfix: u32,
    /// Build number.
    pub build: u32,
}

impl ControllerVersion {
    /// The controller's loop rate, the upper limit of the output frequency: 125 Hz on CB3
    /// (major below 5), 500 Hz on e-Series and later.
    pub fn max_frequency_hz(self) -> f64 {
        if self.major >= 5 { 500.0 } else { 125.0 }
    }
}

impl fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}.{}", self.major, self.minor, self.bugfix, self.build)
    }
}

/// A TEXT_MESSAGE in either protocol's layout.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TextMessage {
    /// Protocol 1: `u8 level`, then the text to the end of the package.
    V1 {
        /// 0 exception, 1 error, 2 warning, 3 info.
        level: u8,
        /// The text.
        text: String,
    },
    /// Protocol 2: length-prefixed message and source, then the level.
    V2 {
        /// The text (at most 255 bytes).
        message: String,
        /// Who wrote it (at most 255 bytes).
        source: String,
        /// 0 exception, 1 error, 2 warning, 3 info.
        level: u8,
    },
}

/// One decoded RTDE package.
#[derive(Clone, Debug, PartialEq)]
pub enum Package {
    /// `V` from a client: the version it asks for.
    RequestProtocolVersion {
        /// 1 or 2 (other numbers are carried as they are, for the controller to refuse).
        version: u16,
    },
    /// `V` from the controller.
    ProtocolVersionReply {
        /// Whether the version was accepted.
        accepted: bool,
    },
    /// `v` from a client (no payload).
    GetUrcontrolVersion,
    /// `v` from the controller.
    UrcontrolVersion(ControllerVersion),
    /// `M`, either direction.
    TextMessage(TextMessage),
    /// `O` from a client.
    SetupOutputs {
        /// The requested rate; `None` under protocol 1, which has no frequency field.
        frequency_hz: Option<f64>,
        /// The field names (a trailing comma is accepted and dropped).
        names: Vec<String>,
    },
    /// `O` from the controller.
    SetupOutputsReply {
        /// The recipe id; `None` under protocol 1.
        recipe_id: Option<u8>,
        /// One answer per requested field, in request order.
        types: Vec<TypeAnswer>,
    },
    /// `I` from a client.
    SetupInputs {
        /// The field names.
        names: Vec<String>,
    },
    /// `I` from the controller.
    SetupInputsReply {
        /// The recipe id (0 when the recipe was refused).
        recipe_id: u8,
        /// One answer per requested field.
        types: Vec<TypeAnswer>,
    },
    /// `S` from a client.
    Start,
    /// `S` from the controller.
    StartReply {
        /// Whether streaming started.
        accepted: bool,
    },
    /// `P` from a client.
    Pause,
    /// `P` from the controller.
    PauseReply {
        /// Whether streaming paused.
        accepted: bool,
    },
    /// `U`: output samples from the controller, input updates from a client.
    Data {
        /// The recipe id; `None` only for controller output under protocol 1.
        recipe_id: Option<u8>,
        /// The packed field values (see [`decode_values`]).
        payload: Vec<u8>,
    },
}

impl Package {
    /// The header's type letter of this package.
    pub fn kind(&self) -> u8 {
        match self {
            Package::RequestProtocolVersion { .. } | Package::ProtocolVersionReply { .. } => {
                kind::REQUEST_PROTOCOL_VERSION
            }
            Package::GetUrcontrolVersion | Package::UrcontrolVersion(_) => kind::GET_URCONTROL_VERSION,
            Package::TextMessage(_) => kind::TEXT_MESSAGE,
            Package::SetupOutputs { .. } | Package::SetupOutputsReply { .. } => kind::SETUP_OUTPUTS,
            Package::SetupInputs { .. } | Package::SetupInputsReply { .. } => kind::SETUP_INPUTS,
            Package::Start | Package::StartReply { .. } => kind::START,
            Package::Pause | Package::PauseReply { .. } => kind::PAUSE,
            Package::Data { .. } => kind::DATA_PACKAGE,
        }
    }
}

/// Bytes that are not an RTDE package. Running out of bytes is not an error ([`decode`]
/// returns `Ok(None)`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The size field is below the header length, so a reader could never advance.
    #[error("package size {size} is below the 3-byte header")]
    SizeTooSmall {
        /// The size field.
        size: u16,
    },
    /// The type byte is not one of the eight package types.
    #[error("unknown package type 0x{byte:02x}")]
    UnknownKind {
        /// The type byte.
        byte: u8,
    },
    /// The payload length does not fit the package type.
    #[error("package '{kind}' has a {got}-byte payload, expected {expected}")]
    BadLength {
        /// The type letter.
        kind: char,
        /// What the layout needs (a description such as `"2"` or `">= 8"`).
        expected: &'static str,
        /// The payload length found.
        got: usize,
    },
    /// A name or type list is not valid UTF-8.
    #[error("package '{kind}' carries a list that is not UTF-8")]
    NotUtf8 {
        /// The type letter.
        kind: char,
    },
    /// A type list names something that is neither a type nor a status word.
    #[error("unknown data type {name:?} in a setup reply")]
    UnknownDataType {
        /// The word (cut to 64 characters).
        name: String,
    },
    /// A boolean byte other than 0 or 1.
    #[error("boolean byte 0x{byte:02x} in a {context}")]
    BadBool {
        /// The byte.
        byte: u8,
        /// Where it was found.
        context: &'static str,
    },
    /// A data payload does not match its recipe's length.
    #[error("data payload of {got} bytes for a recipe of {expected} bytes")]
    DataLength {
        /// The recipe's length.
        expected: usize,
        /// The payload's length.
        got: usize,
    },
    /// A recipe contains `STRING`, which cannot appear in a data package.
    #[error("a STRING field cannot be carried in a data package")]
    StringInData,
}

/// A package that cannot be written.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The package would exceed the 65 535 bytes of the size field.
    #[error("package '{kind}' would be {len} bytes, above the 65535 of the size field")]
    TooLarge {
        /// The type letter.
        kind: char,
        /// The length it would have.
        len: usize,
    },
    /// A protocol 2 text message field is longer than its one-byte length prefix allows.
    #[error("text message {field} is {len} bytes, above the 255 of its length prefix")]
    TextTooLong {
        /// `"message"` or `"source"`.
        field: &'static str,
        /// Its length.
        len: usize,
    },
    /// A value does not have the type its recipe gives it.
    #[error("value {index} is a {got:?}, the recipe says {expected}")]
    ValueType {
        /// The value's position in the recipe.
        index: usize,
        /// The recipe's type.
        expected: DataType,
        /// The value given.
        got: Value,
    },
    /// A different number of values than the recipe has fields.
    #[error("{got} values for a recipe of {expected} fields")]
    ValueCount {
        /// Fields of the recipe.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// A package found in a buffer without copying its payload: what [`peek`] returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    /// The type letter.
    pub kind: u8,
    /// The payload (the package without its header).
    pub payload: &'a [u8],
    /// Bytes of the whole package, for the caller to drop from its buffer.
    pub len: usize,
}

/// Finds the first package in `buf` without decoding its payload.
///
/// `Ok(None)` means more bytes are needed. The type letter is checked here, so a stream of
/// garbage fails on its first header.
pub fn peek(buf: &[u8]) -> Result<Option<Frame<'_>>, DecodeError> {
    if buf.len() < HEADER_LEN {
        return Ok(None);
    }
    let size = u16::from_be_bytes([buf[0], buf[1]]);
    let kind = buf[2];
    if usize::from(size) < HEADER_LEN {
        return Err(DecodeError::SizeTooSmall { size });
    }
    if !matches!(
        kind,
        kind::REQUEST_PROTOCOL_VERSION
            | kind::GET_URCONTROL_VERSION
            | kind::TEXT_MESSAGE
            | kind::DATA_PACKAGE
            | kind::SETUP_OUTPUTS
            | kind::SETUP_INPUTS
            | kind::START
            | kind::PAUSE
    ) {
        return Err(DecodeError::UnknownKind { byte: kind });
    }
    let len = usize::from(size);
    match buf.get(HEADER_LEN..len) {
        Some(payload) => Ok(Some(Frame { kind, payload, len })),
        None => Ok(None),
    }
}

/// Decodes the first package in `buf`.
///
/// `Ok(None)`: need more bytes. `Ok(Some((package, used)))`: the caller drops `used` bytes.
/// `Err`: the bytes are not RTDE; the stream cannot be resynchronised and should be closed.
pub fn decode(buf: &[u8], ctx: Context) -> Result<Option<(Package, usize)>, DecodeError> {
    match peek(buf)? {
        None => Ok(None),
        Some(frame) => Ok(Some((decode_frame(frame, ctx)?, frame.len))),
    }
}

fn bad_len(kind: u8, expected: &'static str, got: usize) -> DecodeError {
    DecodeError::BadLength { kind: char::from(kind), expected, got }
}

fn read_bool(byte: u8, context: &'static str) -> Result<bool, DecodeError> {
    match byte {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(DecodeError::BadBool { byte, context }),
    }
}

fn utf8(kind: u8, bytes: &[u8]) -> Result<&str, DecodeError> {
    std::str::from_utf8(bytes).map_err(|_| DecodeError::NotUtf8 { kind: char::from(kind) })
}

/// Splits a comma-separated list; one trailing comma (ur_rtde writes one) is dropped, and an
/// empty payload is an empty list.
fn split_list(text: &str) -> Vec<String> {
    if text.is_empty() {
        return Vec::new();
    }
    let text = text.strip_suffix(',').unwrap_or(text);
    text.split(',').map(str::to_owned).collect()
}

fn type_list(kind: u8, bytes: &[u8]) -> Result<Vec<TypeAnswer>, DecodeError> {
    split_list(utf8(kind, bytes)?)
        .into_iter()
        .map(|w| {
            TypeAnswer::from_name(&w)
                .ok_or_else(|| DecodeError::UnknownDataType { name: w.chars().take(64).collect() })
        })
        .collect()
}

/// Decodes the payload of a frame found by [`peek`].
pub fn decode_frame(frame: Frame<'_>, ctx: Context) -> Result<Package, DecodeError> {
    let Frame { kind: k, payload: p, .. } = frame;
    let from_client = ctx.sender == Sender::Client;
    let v2 = ctx.version == ProtocolVersion::V2;
    Ok(match k {
        kind::REQUEST_PROTOCOL_VERSION if from_client => match p {
            [a, b] => Package::RequestProtocolVersion { version: u16::from_be_bytes([*a, *b]) },
            _ => return Err(bad_len(k, "2", p.len())),
        },
        kind::REQUEST_PROTOCOL_VERSION => match p {
            [a] => Package::ProtocolVersionReply { accepted: read_bool(*a, "protocol version reply")? },
            _ => return Err(bad_len(k, "1", p.len())),
        },
        kind::GET_URCONTROL_VERSION if from_client => match p {
            [] => Package::GetUrcontrolVersion,
            _ => return Err(bad_len(k, "0", p.len())),
        },
        kind::GET_URCONTROL_VERSION => {
            if p.len() != 16 {
                return Err(bad_len(k, "16", p.len()));
            }
            let word = |i: usize| u32::from_be_bytes([p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]]);
            Package::UrcontrolVersion(ControllerVersion {
                major: word(0),
                minor: word(1),
                bugfix: word(2),
                build: word(3),
            })
        }
        kind::TEXT_MESSAGE if v2 => {
            let (&msg_len, rest) = p.split_first().ok_or_else(|| bad_len(k, ">= 3", p.len()))?;
            let message =
                rest.get(..usize::from(msg_len)).ok_or_else(|| bad_len(k, ">= 3 + lengths", p.len()))?;
            let rest = &rest[usize::from(msg_len)..];
            let (&src_len, rest) = rest.split_first().ok_or_else(|| bad_len(k, ">= 3 + lengths", p.len()))?;
            let source =
                rest.get(..usize::from(src_len)).ok_or_else(|| bad_len(k, ">= 3 + lengths", p.len()))?;
            let rest = &rest[usize::from(src_len)..];
            let level = match rest {
                [level] => *level,
                _ => return Err(bad_len(k, "3 + lengths", p.len())),
            };
            Package::TextMessage(TextMessage::V2 {
                message: String::from_utf8_lossy(message).into_owned(),
                source: String::from_utf8_lossy(source).into_owned(),
                level,
            })
        }
        kind::TEXT_MESSAGE => {
            let (&level, text) = p.split_first().ok_or_else(|| bad_len(k, ">= 1", p.len()))?;
            Package::TextMessage(TextMessage::V1 { level, text: String::from_utf8_lossy(text).into_owned() })
        }
        kind::SETUP_OUTPUTS if from_client => {
            let (frequency_hz, names) = if v2 {
                let f = p.get(..8).ok_or_else(|| bad_len(k, ">= 8", p.len()))?;
                let mut b = [0u8; 8];
                b.copy_from_slice(f);
                (Some(f64::from_be_bytes(b)), &p[8..])
            } else {
                (None, p)
            };
            Package::SetupOutputs { frequency_hz, names: split_list(utf8(k, names)?) }
        }
        kind::SETUP_OUTPUTS => {
            if v2 {
                let (&id, types) = p.split_first().ok_or_else(|| bad_len(k, ">= 1", p.len()))?;
                Package::SetupOutputsReply { recipe_id: Some(id), types: type_list(k, types)? }
            } else {
                Package::SetupOutputsReply { recipe_id: None, types: type_list(k, p)? }
            }
        }
        kind::SETUP_INPUTS if from_client => Package::SetupInputs { names: split_list(utf8(k, p)?) },
        kind::SETUP_INPUTS => {
            let (&id, types) = p.split_first().ok_or_else(|| bad_len(k, ">= 1", p.len()))?;
            Package::SetupInputsReply { recipe_id: id, types: type_list(k, types)? }
        }
        kind::START | kind::PAUSE if from_client => {
            if !p.is_empty() {
                return Err(bad_len(k, "0", p.len()));
            }
            if k == kind::START { Package::Start } else { Package::Pause }
        }
        kind::START | kind::PAUSE => {
            let accepted = match p {
                [a] => read_bool(*a, "start/pause reply")?,
                _ => return Err(bad_len(k, "1", p.len())),
            };
            if k == kind::START { Package::StartReply { accepted } } else { Package::PauseReply { accepted } }
        }
        kind::DATA_PACKAGE => {
            // Controller output under protocol 1 has no recipe id; everything else has one.
            if !from_client && !v2 {
                Package::Data { recipe_id: None, payload: p.to_vec() }
            } else {
                let (&id, rest) = p.split_first().ok_or_else(|| bad_len(k, ">= 1", p.len()))?;
                Package::Data { recipe_id: Some(id), payload: rest.to_vec() }
            }
        }
        other => return Err(DecodeError::UnknownKind { byte: other }),
    })
}

fn join_into(out: &mut Vec<u8>, words: impl Iterator<Item = impl AsRef<str>>) {
    let mut last_empty = false;
    for (i, w) in words.enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(w.as_ref().as_bytes());
        last_empty = w.as_ref().is_empty();
    }
    // A list whose last name is empty needs the trailing comma a reader drops, or the empty
    // name would vanish on the way back (found by the fuzz target).
    if last_empty {
        out.push(b',');
    }
}

/// Appends `pkg` to `out` and returns the bytes written.
///
/// The layout follows the package variant (a `SetupOutputs` with a frequency is a protocol 2
/// request, one without a protocol 1 request), so no context is needed. Name lists are
/// written without a trailing comma. On error nothing is appended.
pub fn encode(pkg: &Package, out: &mut Vec<u8>) -> Result<usize, EncodeError> {
    let start = out.len();
    out.extend_from_slice(&[0, 0, pkg.kind()]);
    match pkg {
        Package::RequestProtocolVersion { version } => out.extend_from_slice(&version.to_be_bytes()),
        Package::ProtocolVersionReply { accepted }
        | Package::StartReply { accepted }
        | Package::PauseReply { accepted } => out.push(u8::from(*accepted)),
        Package::GetUrcontrolVersion | Package::Start | Package::Pause => {}
        Package::UrcontrolVersion(v) => {
            for w in [v.major, v.minor, v.bugfix, v.build] {
                out.extend_from_slice(&w.to_be_bytes());
            }
        }
        Package::TextMessage(TextMessage::V1 { level, text }) => {
            out.push(*level);
            out.extend_from_slice(text.as_bytes());
        }
        Package::TextMessage(TextMessage::V2 { message, source, level }) => {
            for (field, s) in [("message", message), ("source", source)] {
                let Ok(n) = u8::try_from(s.len()) else {
                    out.truncate(start);
                    return Err(EncodeError::TextTooLong { field, len: s.len() });
                };
                out.push(n);
                out.extend_from_slice(s.as_bytes());
            }
            out.push(*level);
        }
        Package::SetupOutputs { frequency_hz, names } => {
            if let Some(f) = frequency_hz {
                out.extend_from_slice(&f.to_be_bytes());
            }
            join_into(out, names.iter());
        }
        Package::SetupOutputsReply { recipe_id, types } => {
            if let Some(id) = recipe_id {
                out.push(*id);
            }
            join_into(out, types.iter().map(|t| t.name()));
        }
        Package::SetupInputs { names } => join_into(out, names.iter()),
        Package::SetupInputsReply { recipe_id, types } => {
            out.push(*recipe_id);
            join_into(out, types.iter().map(|t| t.name()));
        }
        Package::Data { recipe_id, payload } => {
            if let Some(id) = recipe_id {
                out.push(*id);
            }
            out.extend_from_slice(payload);
        }
    }
    finish_header(out, start, pkg.kind())
}

fn finish_header(out: &mut Vec<u8>, start: usize, kind: u8) -> Result<usize, EncodeError> {
    let len = out.len() - start;
    let Ok(size) = u16::try_from(len) else {
        out.truncate(start);
        return Err(EncodeError::TooLarge { kind: char::from(kind), len });
    };
    out[start..start + 2].copy_from_slice(&size.to_be_bytes());
    Ok(len)
}

/// Appends a data package built directly from values, without an intermediate payload
/// vector: the hot path of a 500 Hz control loop.
pub fn encode_data(
    recipe_id: Option<u8>,
    types: &[DataType],
    values: &[Value],
    out: &mut Vec<u8>,
) -> Result<usize, EncodeError> {
    let start = out.len();
    out.extend_from_slice(&[0, 0, kind::DATA_PACKAGE]);
    if let Some(id) = recipe_id {
        out.push(id);
    }
    if let Err(e) = encode_values(types, values, out) {
        out.truncate(start);
        return Err(e);
    }
    finish_header(out, start, kind::DATA_PACKAGE)
}

/// One field value of a data package.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// `BOOL`.
    Bool(bool),
    /// `UINT8`.
    Uint8(u8),
    /// `UINT32`.
    Uint32(u32),
    /// `UINT64`.
    Uint64(u64),
    /// `INT32`.
    Int32(i32),
    /// `DOUBLE`.
    Double(f64),
    /// `VECTOR3D`.
    Vector3d([f64; 3]),
    /// `VECTOR6D`.
    Vector6d([f64; 6]),
    /// `VECTOR6INT32`.
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`.
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The type of this value.
    pub fn data_type(&self) -> DataType {
        match self {
            Value::Bool(_) => DataType::Bool,
            Value::Uint8(_) => DataType::Uint8,
            Value::Uint32(_) => DataType::Uint32,
            Value::Uint64(_) => DataType::Uint64,
            Value::Int32(_) => DataType::Int32,
            Value::Double(_) => DataType::Double,
            Value::Vector3d(_) => DataType::Vector3d,
            Value::Vector6d(_) => DataType::Vector6d,
            Value::Vector6Int32(_) => DataType::Vector6Int32,
            Value::Vector6Uint32(_) => DataType::Vector6Uint32,
        }
    }

    /// The value as a double, for the scalar numeric types.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Bool(b) => Some(f64::from(u8::from(b))),
            Value::Uint8(v) => Some(f64::from(v)),
            Value::Uint32(v) => Some(f64::from(v)),
            Value::Uint64(v) => Some(v as f64),
            Value::Int32(v) => Some(f64::from(v)),
            Value::Double(v) => Some(v),
            _ => None,
        }
    }

    /// The value as an integer, for the integer and boolean types.
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Bool(b) => Some(i64::from(b)),
            Value::Uint8(v) => Some(i64::from(v)),
            Value::Uint32(v) => Some(i64::from(v)),
            Value::Uint64(v) => i64::try_from(v).ok(),
            Value::Int32(v) => Some(i64::from(v)),
            _ => None,
        }
    }

    /// The value as six doubles, for `VECTOR6D`.
    pub fn as_vector6d(&self) -> Option<[f64; 6]> {
        match *self {
            Value::Vector6d(v) => Some(v),
            _ => None,
        }
    }

    /// The zero (or false) value of a type; `None` for `STRING`.
    pub fn zero(t: DataType) -> Option<Value> {
        Some(match t {
            DataType::Bool => Value::Bool(false),
            DataType::Uint8 => Value::Uint8(0),
            DataType::Uint32 => Value::Uint32(0),
            DataType::Uint64 => Value::Uint64(0),
            DataType::Int32 => Value::Int32(0),
            DataType::Double => Value::Double(0.0),
            DataType::Vector3d => Value::Vector3d([0.0; 3]),
            DataType::Vector6d => Value::Vector6d([0.0; 6]),
            DataType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            DataType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
            DataType::String => return None,
        })
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Bool(v) => write!(f, "{v}"),
            Value::Uint8(v) => write!(f, "{v}"),
            Value::Uint32(v) => write!(f, "{v}"),
            Value::Uint64(v) => write!(f, "{v}"),
            Value::Int32(v) => write!(f, "{v}"),
            Value::Double(v) => write!(f, "{v}"),
            Value::Vector3d(v) => write!(f, "{v:?}"),
            Value::Vector6d(v) => write!(f, "{v:?}"),
            Value::Vector6Int32(v) => write!(f, "{v:?}"),
            Value::Vector6Uint32(v) => write!(f, "{v:?}"),
        }
    }
}

/// Bytes of a data payload for a recipe of `types`.
pub fn payload_len(types: &[DataType]) -> Result<usize, DecodeError> {
    types.iter().try_fold(0usize, |acc, t| Ok(acc + t.size().ok_or(DecodeError::StringInData)?))
}

fn f64_at(p: &[u8], at: usize) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&p[at..at + 8]);
    f64::from_be_bytes(b)
}

fn u32_at(p: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([p[at], p[at + 1], p[at + 2], p[at + 3]])
}

/// Decodes one value of type `t` at the start of `p`, which must hold at least its size.
fn value_at(t: DataType, p: &[u8]) -> Result<Value, DecodeError> {
    Ok(match t {
        DataType::Bool => Value::Bool(read_bool(p[0], "BOOL field")?),
        DataType::Uint8 => Value::Uint8(p[0]),
        DataType::Uint32 => Value::Uint32(u32_at(p, 0)),
        DataType::Int32 => Value::Int32(u32_at(p, 0) as i32),
        DataType::Uint64 => {
            let mut b = [0u8; 8];
            b.copy_from_slice(&p[..8]);
            Value::Uint64(u64::from_be_bytes(b))
        }
        DataType::Double => Value::Double(f64_at(p, 0)),
        DataType::Vector3d => Value::Vector3d(std::array::from_fn(|i| f64_at(p, 8 * i))),
        DataType::Vector6d => Value::Vector6d(std::array::from_fn(|i| f64_at(p, 8 * i))),
        DataType::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(|i| u32_at(p, 4 * i) as i32)),
        DataType::Vector6Uint32 => Value::Vector6Uint32(std::array::from_fn(|i| u32_at(p, 4 * i))),
        DataType::String => return Err(DecodeError::StringInData),
    })
}

/// Decodes a data payload (without its recipe id) into one value per recipe field.
pub fn decode_values(types: &[DataType], payload: &[u8]) -> Result<Vec<Value>, DecodeError> {
    let expected = payload_len(types)?;
    if payload.len() != expected {
        return Err(DecodeError::DataLength { expected, got: payload.len() });
    }
    let mut out = Vec::with_capacity(types.len());
    let mut at = 0;
    for &t in types {
        out.push(value_at(t, &payload[at..])?);
        at += t.size().unwrap_or(0);
    }
    Ok(out)
}

/// Decodes data payloads of one recipe field by field without allocating: the reader a
/// control loop keeps for its output recipe.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecipeLayout {
    types: Vec<DataType>,
    offsets: Vec<usize>,
    len: usize,
}

impl RecipeLayout {
    /// The layout of a recipe; `STRING` is refused.
    pub fn new(types: &[DataType]) -> Result<RecipeLayout, DecodeError> {
        let mut offsets = Vec::with_capacity(types.len());
        let mut len = 0;
        for t in types {
            offsets.push(len);
            len += t.size().ok_or(DecodeError::StringInData)?;
        }
        Ok(RecipeLayout { types: types.to_vec(), offsets, len })
    }

    /// The field types.
    pub fn types(&self) -> &[DataType] {
        &self.types
    }

    /// Payload bytes of one sample.
    pub fn payload_len(&self) -> usize {
        self.len
    }

    /// Checks a payload's length; every field read after a successful check is in bounds.
    pub fn check(&self, payload: &[u8]) -> Result<(), DecodeError> {
        if payload.len() == self.len {
            Ok(())
        } else {
            Err(DecodeError::DataLength { expected: self.len, got: payload.len() })
        }
    }

    /// Field `index` of a payload; `None` when the index is out of range.
    pub fn field(&self, payload: &[u8], index: usize) -> Option<Result<Value, DecodeError>> {
        let t = *self.types.get(index)?;
        if let Err(e) = self.check(payload) {
            return Some(Err(e));
        }
        Some(value_at(t, &payload[self.offsets[index]..]))
    }
}

/// Appends the packed values of a recipe of `types` to `out`.
pub fn encode_values(types: &[DataType], values: &[Value], out: &mut Vec<u8>) -> Result<(), EncodeError> {
    if types.len() != values.len() {
        return Err(EncodeError::ValueCount { expected: types.len(), got: values.len() });
    }
    let start = out.len();
    for (index, (&t, v)) in types.iter().zip(values).enumerate() {
        if v.data_type() != t {
            out.truncate(start);
            return Err(EncodeError::ValueType { index, expected: t, got: *v });
        }
        match *v {
            Value::Bool(b) => out.push(u8::from(b)),
            Value::Uint8(x) => out.push(x),
            Value::Uint32(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Uint64(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Int32(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Double(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Vector3d(a) => a.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(a) => a.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(a) => a.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(a) => a.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
        (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
    }

    /// `(context, bytes, package)`: decode gives the package and uses every byte; encode gives
    /// the bytes back (unless `encodes_back` is false because the input had a trailing comma).
    fn check(ctx: Context, bytes: &[u8], expect: Package, encodes_back: bool) {
        let (pkg, used) = decode(bytes, ctx).unwrap().unwrap();
        assert_eq!(pkg, expect);
        assert_eq!(used, bytes.len());
        for cut in 0..bytes.len() {
            assert_eq!(decode(&bytes[..cut], ctx), Ok(None), "prefix of {cut} bytes");
        }
        if encodes_back {
            let mut out = Vec::new();
            encode(&pkg, &mut out).unwrap();
            assert_eq!(out, bytes);
        }
    }

    const C2: Context = Context { sender: Sender::Client, version: ProtocolVersion::V2 };
    const S2: Context = Context { sender: Sender::Server, version: ProtocolVersion::V2 };
    const C1: Context = Context { sender: Sender::Client, version: ProtocolVersion::V1 };
    const S1: Context = Context { sender: Sender::Server, version: ProtocolVersion::V1 };

    fn names(s: &str) -> Vec<String> {
        s.split(',').map(str::to_owned).collect()
    }

    #[test]
    fn receive_interface_handshake_from_the_transcript() {
        // rtde-handshake.md section 1, rows 1-8.
        check(C2, &hex("0005 56 0002"), Package::RequestProtocolVersion { version: 2 }, true);
        check(S2, &hex("0004 56 01"), Package::ProtocolVersionReply { accepted: true }, true);
        check(C2, &hex("0003 76"), Package::GetUrcontrolVersion, true);
        check(
            S2,
            &hex("0013 76 00000005 0000000b 00000000 00000000"),
            Package::UrcontrolVersion(ControllerVersion { major: 5, minor: 11, bugfix: 0, build: 0 }),
            true,
        );
        let mut o = hex("0045 4f 407f400000000000");
        o.extend_from_slice(b"timestamp,actual_q,actual_TCP_pose,robot_mode,safety_mode,");
        check(
            C2,
            &o,
            Package::SetupOutputs {
                frequency_hz: Some(500.0),
                names: names("timestamp,actual_q,actual_TCP_pose,robot_mode,safety_mode"),
            },
            false,
        );
        let mut r = hex("0028 4f 01");
        r.extend_from_slice(b"DOUBLE,VECTOR6D,VECTOR6D,INT32,INT32");
        use DataType::{Double, Int32, Vector6d};
        check(
            S2,
            &r,
            Package::SetupOutputsReply {
                recipe_id: Some(1),
                types: [Double, Vector6d, Vector6d, Int32, Int32].map(TypeAnswer::Type).to_vec(),
            },
            true,
        );
        check(C2, &hex("0003 53"), Package::Start, true);
        check(S2, &hex("0004 53 01"), Package::StartReply { accepted: true }, true);
    }

    #[test]
    fn a_data_sample_from_the_transcript_decodes_field_by_field() {
        // rtde-handshake.md section 1: 116 bytes, recipe 1, timestamp 100.75 and actual_q.
        let mut bytes = hex("0074 55 01 4059300659e9dee0 0000000000000000 bff91eb851eb851f 3ff91eb851eb851f");
        bytes.extend_from_slice(&(-1.57f64).to_be_bytes());
        bytes.extend_from_slice(&(-1.57f64).to_be_bytes());
        bytes.extend_from_slice(&0f64.to_be_bytes());
        bytes.extend(std::iter::repeat_n(0u8, 48));
        bytes.extend_from_slice(&7i32.to_be_bytes());
        bytes.extend_from_slice(&1i32.to_be_bytes());
        assert_eq!(bytes.len(), 0x74);
        let (pkg, used) = decode(&bytes, S2).unwrap().unwrap();
        assert_eq!(used, 116);
        let Package::Data { recipe_id: Some(1), payload } = pkg else { panic!("{pkg:?}") };
        use DataType::{Double, Int32, Vector6d};
        let values = decode_values(&[Double, Vector6d, Vector6d, Int32, Int32], &payload).unwrap();
        let Value::Double(t) = values[0] else { panic!() };
        assert!((t - 100.75).abs() < 1e-3, "{t}");
        assert_eq!(values[1], Value::Vector6d([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]));
        assert_eq!(values[3], Value::Int32(7));
        assert_eq!(values[4], Value::Int32(1));
        let layout = RecipeLayout::new(&[Double, Vector6d, Vector6d, Int32, Int32]).unwrap();
        assert_eq!(layout.payload_len(), 112);
        assert_eq!(layout.field(&payload, 3), Some(Ok(Value::Int32(7))));
        assert_eq!(layout.field(&payload, 5), None);
    }

    #[test]
    fn control_interface_packages_from_the_transcript() {
        use DataType::{Double, Int32, Uint8, Uint32, Vector6d};
        // Input recipe 4 and 23 (section 2.1).
        let mut i4 = hex("0018 49");
        i4.extend_from_slice(b"input_int_register_0,");
        check(C2, &i4, Package::SetupInputs { names: names("input_int_register_0") }, false);
        let mut i4r = hex("0009 49 04");
        i4r.extend_from_slice(b"INT32");
        check(
            S2,
            &i4r,
            Package::SetupInputsReply { recipe_id: 4, types: vec![TypeAnswer::Type(Int32)] },
            true,
        );
        let mut i23 = hex("002e 49");
        i23.extend_from_slice(b"input_int_register_0,external_force_torque,");
        check(
            C2,
            &i23,
            Package::SetupInputs { names: names("input_int_register_0,external_force_torque") },
            false,
        );
        let mut i23r = hex("0012 49 17");
        i23r.extend_from_slice(b"INT32,VECTOR6D");
        check(
            S2,
            &i23r,
            Package::SetupInputsReply {
                recipe_id: 23,
                types: vec![TypeAnswer::Type(Int32), TypeAnswer::Type(Vector6d)],
            },
            true,
        );
        // Clear (recipe 4, command 0), stopL, stopScript (section 2.3).
        check(
            C2,
            &hex("0008 55 04 00000000"),
            Package::Data { recipe_id: Some(4), payload: vec![0; 4] },
            true,
        );
        let stop_l = hex("0014 55 13 00000021 3fe0000000000000 00000000");
        let (pkg, _) = decode(&stop_l, C2).unwrap().unwrap();
        let Package::Data { recipe_id: Some(19), payload } = pkg else { panic!() };
        assert_eq!(
            decode_values(&[Int32, Double, Int32], &payload).unwrap(),
            vec![Value::Int32(33), Value::Double(0.5), Value::Int32(0)]
        );
        check(
            C2,
            &hex("0008 55 04 000000ff"),
            Package::Data { recipe_id: Some(4), payload: hex("000000ff") },
            true,
        );
        // RTDEIOInterface: setStandardDigitalOut(0, True) and the speed slider (section 3).
        let (pkg, _) = decode(&hex("000a 55 02 0000000d 01 01"), C2).unwrap().unwrap();
        let Package::Data { recipe_id: Some(2), payload } = pkg else { panic!() };
        assert_eq!(
            decode_values(&[Int32, Uint8, Uint8], &payload).unwrap(),
            vec![Value::Int32(13), Value::Uint8(1), Value::Uint8(1)]
        );
        let (pkg, _) = decode(&hex("0014 55 04 00000016 00000001 3fe0000000000000"), C2).unwrap().unwrap();
        let Package::Data { payload, .. } = pkg else { panic!() };
        assert_eq!(
            decode_values(&[Int32, Uint32, Double], &payload).unwrap(),
            vec![Value::Int32(22), Value::Uint32(1), Value::Double(0.5)]
        );
    }

    #[test]
    fn replies_with_status_words() {
        let mut r = hex("0000 49 00");
        r.extend_from_slice(b"IN_USE,NOT_FOUND,DOUBLE");
        let n = r.len() as u16;
        r[..2].copy_from_slice(&n.to_be_bytes());
        check(
            S2,
            &r,
            Package::SetupInputsReply {
                recipe_id: 0,
                types: vec![TypeAnswer::InUse, TypeAnswer::NotFound, TypeAnswer::Type(DataType::Double)],
            },
            true,
        );
    }

    #[test]
    fn protocol_one_layouts() {
        let mut o = hex("0000 4f");
        o.extend_from_slice(b"timestamp,actual_q");
        let n = o.len() as u16;
        o[..2].copy_from_slice(&n.to_be_bytes());
        check(C1, &o, Package::SetupOutputs { frequency_hz: None, names: names("timestamp,actual_q") }, true);
        let mut r = hex("0000 4f");
        r.extend_from_slice(b"DOUBLE,VECTOR6D");
        let n = r.len() as u16;
        r[..2].copy_from_slice(&n.to_be_bytes());
        check(
            S1,
            &r,
            Package::SetupOutputsReply {
                recipe_id: None,
                types: vec![TypeAnswer::Type(DataType::Double), TypeAnswer::Type(DataType::Vector6d)],
            },
            true,
        );
        check(S1, &hex("0006 55 01 02 03"), Package::Data { recipe_id: None, payload: vec![1, 2, 3] }, true);
        check(
            S1,
            &[&hex("0007 4d 02")[..], b"hey"].concat(),
            Package::TextMessage(TextMessage::V1 { level: 2, text: "hey".into() }),
            true,
        );
        check(
            S2,
            &[&hex("000b 4d 03")[..], b"hey", &[2], b"ur", &[1]].concat(),
            Package::TextMessage(TextMessage::V2 { message: "hey".into(), source: "ur".into(), level: 1 }),
            true,
        );
        check(C2, &hex("0003 50"), Package::Pause, true);
        check(S2, &hex("0004 50 01"), Package::PauseReply { accepted: true }, true);
    }

    #[test]
    fn garbage_is_a_typed_error() {
        assert_eq!(decode(&hex("0002 56"), C2), Err(DecodeError::SizeTooSmall { size: 2 }));
        assert_eq!(decode(&hex("0000 56"), C2), Err(DecodeError::SizeTooSmall { size: 0 }));
        assert_eq!(decode(&hex("0003 58"), C2), Err(DecodeError::UnknownKind { byte: 0x58 }));
        assert!(matches!(decode(&hex("0004 56 02"), C2), Err(DecodeError::BadLength { kind: 'V', .. })));
        assert_eq!(
            decode(&hex("0004 56 02"), S2),
            Err(DecodeError::BadBool { byte: 2, context: "protocol version reply" })
        );
        assert!(matches!(decode(&hex("0004 53 00"), C2), Err(DecodeError::BadLength { .. })));
        assert!(matches!(decode(&hex("0006 4f 01 ff fe"), S2), Err(DecodeError::NotUtf8 { kind: 'O' })));
        let mut bad_type = hex("0008 4f 01");
        bad_type.extend_from_slice(b"FLOAT");
        assert!(matches!(decode(&bad_type, S2), Err(DecodeError::UnknownDataType { .. })));
        assert!(matches!(
            decode(&hex("0006 4d 05 61 62"), S2),
            Err(DecodeError::BadLength { kind: 'M', .. })
        ));
        assert_eq!(
            decode_values(&[DataType::Double], &[0; 7]),
            Err(DecodeError::DataLength { expected: 8, got: 7 })
        );
        assert_eq!(decode_values(&[DataType::String], &[]), Err(DecodeError::StringInData));
        assert_eq!(
            decode_values(&[DataType::Bool], &[3]),
            Err(DecodeError::BadBool { byte: 3, context: "BOOL field" })
        );
    }

    #[test]
    fn two_packages_in_one_buffer_and_a_split_one() {
        let mut buf = hex("0004 56 01 0003 76");
        buf.extend_from_slice(&hex("0013 76 00000005")); // partial third package
        let (a, n) = decode(&buf, S2).unwrap().unwrap();
        assert_eq!(a, Package::ProtocolVersionReply { accepted: true });
        assert!(matches!(decode(&buf[n..], C2), Ok(Some((Package::GetUrcontrolVersion, 3)))));
        assert_eq!(decode(&buf[n + 3..], S2), Ok(None));
    }

    #[test]
    fn an_empty_last_name_survives_the_round_trip() {
        // fuzz/artifacts crash-7d3062d5: `I` with names "…I,," decoded to [.., ""], encoded
        // to "…I," and decoded again without the empty name.
        for names in [vec!["a".to_owned(), String::new()], vec![String::new()], vec![]] {
            let pkg = Package::SetupInputs { names };
            let mut out = Vec::new();
            encode(&pkg, &mut out).unwrap();
            assert_eq!(decode(&out, C2).unwrap().unwrap().0, pkg);
        }
        let crash = [0u8, 14, 73, 65, 122, 4, 0, 73, 41, 0, 4, 73, 44, 44];
        let (pkg, _) = decode(&crash, C2).unwrap().unwrap();
        let mut out = Vec::new();
        encode(&pkg, &mut out).unwrap();
        assert_eq!(decode(&out, C2).unwrap().unwrap().0, pkg);
    }

    #[test]
    fn encoding_errors_leave_the_buffer_untouched() {
        let mut out = vec![9];
        let long = "x".repeat(70_000);
        let err = encode(&Package::SetupInputs { names: vec![long] }, &mut out).unwrap_err();
        assert!(matches!(err, EncodeError::TooLarge { kind: 'I', .. }));
        let err = encode(
            &Package::TextMessage(TextMessage::V2 {
                message: "m".repeat(256),
                source: String::new(),
                level: 0,
            }),
            &mut out,
        )
        .unwrap_err();
        assert_eq!(err, EncodeError::TextTooLong { field: "message", len: 256 });
        let err = encode_data(Some(1), &[DataType::Int32], &[Value::Double(1.0)], &mut out).unwrap_err();
        assert!(matches!(err, EncodeError::ValueType { index: 0, .. }));
        assert_eq!(out, vec![9]);
    }
}
