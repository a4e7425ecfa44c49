//! The one error type every stage returns; `main` prints it and maps it to an exit code.

use std::fmt;

/// What went wrong, in the user's terms. `Input` errors (bad configuration, bad or mismatched
/// files, bad arguments) exit with code 2; everything else with 1.
#[derive(Debug)]
pub enum Error {
    /// The user's input is wrong: configuration, arguments, a file that does not fit.
    Input(String),
    /// The work itself failed (I/O, a failed simulation that ends the run, ...).
    Failed(String),
}

impl Error {
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }
    pub fn failed(msg: impl Into<String>) -> Self {
        Error::Failed(msg.into())
    }
    /// Process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) => 2,
            Error::Failed(_) => 1,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(m) | Error::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;
