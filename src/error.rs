//! Error type of the library. The CLI maps [`Error::exit_code`] to the process
//! exit status: 2 for bad usage or bad input, 130 for an interruption
//! (Ctrl-C), 1 for anything else.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A bad command-line value (exit code 2).
    #[error("{0}")]
    Usage(String),
    /// A bad input file (exit code 2); `line`/`column` are 1-based.
    #[error("{}:{}:{}: {}", path.display(), line, column, message)]
    Input {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// An I/O failure (exit code 1).
    #[error("{context}: {source}")]
    Io {
        context: String,
        #[source]
        source: std::io::Error,
    },
    /// Stopped by an interruption (Ctrl-C) (exit code 130, as a shell
    /// reports a process ended by SIGINT).
    #[error("{0}")]
    Interrupted(String),
    /// Anything else (exit code 1).
    #[error("{0}")]
    Other(String),
}

impl Error {
    pub fn usage(msg: impl Into<String>) -> Self {
        Error::Usage(msg.into())
    }

    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io {
            context: context.into(),
            source,
        }
    }

    /// Process exit code for this error: 2 for usage and input errors, 130
    /// for an interruption, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Usage(_) | Error::Input { .. } => 2,
            Error::Interrupted(_) => 130,
            _ => 1,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
