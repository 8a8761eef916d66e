//! Sending URScript to the controller's script ports (30001–30003).
//!
//! A program is sent as plain text and nothing else: the controller compiles it when the
//! final top-level `end` arrives, stops whatever program runs, and starts the new one.

use std::io::{self, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// The primary client port.
pub const PRIMARY_PORT: u16 = 30001;
/// The secondary client port.
pub const SECONDARY_PORT: u16 = 30002;
/// The real-time client port (ur_rtde sends its script here).
pub const REALTIME_PORT: u16 = 30003;

/// Errors of the script sender.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScriptError {
    /// The socket failed.
    #[error("script port: {0}")]
    Io(#[from] io::Error),
    /// The text is not one complete `def`/`sec` program.
    #[error("not a URScript program: {0}")]
    NotAProgram(&'static str),
    /// The address did not resolve.
    #[error("script port: cannot resolve the address")]
    Resolve,
}

/// Checks that `program` is one `def name():` or `sec name():` block ending in `end`.
pub fn check_program(program: &str) -> Result<(), ScriptError> {
    let first = program.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let first = first.trim();
    if !((first.starts_with("def ") || first.starts_with("sec ")) && first.ends_with("):")) {
        return Err(ScriptError::NotAProgram("the first line must be `def name():` or `sec name():`"));
    }
    let last = program.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("");
    if last.trim() != "end" {
        return Err(ScriptError::NotAProgram("the last line must be `end`"));
    }
    Ok(())
}

/// Connects to a script port, writes the program (with a final newline) and closes.
pub fn send_program(addr: impl ToSocketAddrs, program: &str, timeout: Duration) -> Result<(), ScriptError> {
    check_program(program)?;
    let addr = addr.to_socket_addrs()?.next().ok_or(ScriptError::Resolve)?;
    let mut stream = TcpStream::connect_timeout(&addr, timeout)?;
    stream.set_write_timeout(Some(timeout))?;
    stream.write_all(program.as_bytes())?;
    if !program.ends_with('\n') {
        stream.write_all(b"\n")?;
    }
    stream.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn programs_are_checked_before_sending() {
        assert!(check_program("def p():\n  textmsg(\"hi\")\nend\n").is_ok());
        assert!(check_program("sec s():\n  set_standard_digital_out(0, True)\nend").is_ok());
        assert!(check_program("textmsg(\"hi\")\n").is_err());
        assert!(check_program("def p():\n  textmsg(\"hi\")\n").is_err());
    }
}
