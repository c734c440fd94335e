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
    /// A GPU failure (exit code 1): which step failed, and what the driver
    /// or the check said.
    #[error("{message}")]
    Gpu { kind: GpuFailure, message: String },
    /// Encoding or decoding JSON (exit code 1): what was being written or
    /// read.
    #[error("{context}: {source}")]
    Json {
        context: String,
        #[source]
        source: serde_json::Error,
    },
    /// Writing or reading CSV (exit code 1): which file or table.
    #[error("{context}: {source}")]
    Csv {
        context: String,
        #[source]
        source: csv::Error,
    },
    /// Writing a TOML value (exit code 1): what was being written.
    #[error("{context}: {source}")]
    Toml {
        context: String,
        #[source]
        source: toml::ser::Error,
    },
    /// Starting the CPU backend's thread pool (exit code 1).
    #[error("thread pool: {0}")]
    ThreadPool(#[source] rayon::ThreadPoolBuildError),
    /// A bond graph that the structural analysis cannot complete (exit
    /// code 1): which model, and why (a causality conflict, an algebraic
    /// loop, an undetermined variable).
    #[error("{model}: {message}")]
    Analysis { model: String, message: String },
    /// Drawing a figure (exit code 1): which figure, and what the plotting
    /// library said (its error types borrow the drawing backend, so its
    /// text is kept).
    #[error("{figure}: {message}")]
    Plot { figure: String, message: String },
    /// Writing or reading a Parquet file (exit code 1): which file.
    #[cfg(feature = "parquet")]
    #[error("{}: {source}", path.display())]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// A value the model, the simulator or a campaign does not accept
    /// (exit code 2), not yet located in a file or at a flag.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// Anything else (exit code 1).
    #[error("{0}")]
    Other(String),
}

/// A value that the model, the simulator or a campaign does not accept:
/// which key it is (a dotted parameter path such as `vehicle.mass`, or an
/// argument's name) and why. The library returns it unlocated; its caller
/// locates it: at the key's line of a campaign file ([`Error::Input`]), at a
/// flag ([`Error::Usage`]), or at a Python argument.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct Invalid {
    /// The key or argument the message is about (may be empty where the
    /// value has no name of its own, e.g. a run's horizon before the caller
    /// names it).
    pub key: String,
    /// What is wrong, as it is printed (it names the key where it has one).
    pub message: String,
}

impl Invalid {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Invalid {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// What failed on the GPU path (see [`Error::Gpu`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GpuFailure {
    /// No usable adapter.
    Adapter,
    /// Opening a device on an adapter.
    Device,
    /// Baking, parsing or validating WGSL, or compiling it into a module.
    Shader,
    /// Making a kernel (entry point, bindings, pipeline).
    Kernel,
    /// Creating or writing a buffer (size limits, range, alignment).
    Buffer,
    /// Dispatching a kernel or waiting for it, or a kernel cut short by
    /// the driver.
    Dispatch,
    /// Reading a buffer back.
    Readback,
    /// A batch the GPU backend cannot hold (platoon size, fault count,
    /// step count, fault profile).
    Batch,
}

impl Error {
    pub fn usage(msg: impl Into<String>) -> Self {
        Error::Usage(msg.into())
    }

    pub fn gpu(kind: GpuFailure, message: impl Into<String>) -> Self {
        Error::Gpu {
            kind,
            message: message.into(),
        }
    }

    pub fn json(context: impl Into<String>, source: serde_json::Error) -> Self {
        Error::Json {
            context: context.into(),
            source,
        }
    }

    pub fn csv(context: impl Into<String>, source: csv::Error) -> Self {
        Error::Csv {
            context: context.into(),
            source,
        }
    }

    pub fn toml(context: impl Into<String>, source: toml::ser::Error) -> Self {
        Error::Toml {
            context: context.into(),
            source,
        }
    }

    pub fn plot(figure: impl Into<String>, message: impl std::fmt::Display) -> Self {
        Error::Plot {
            figure: figure.into(),
            message: message.to_string(),
        }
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
            Error::Usage(_) | Error::Input { .. } | Error::Invalid(_) => 2,
            Error::Interrupted(_) => 130,
            _ => 1,
        }
    }
}

/// 1-based (line, column) of byte offset `at` in `text`.
pub fn line_col(text: &str, at: usize) -> (usize, usize) {
    let at = at.min(text.len());
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|p| at - p).unwrap_or(at + 1);
    (line, col)
}

pub type Result<T> = std::result::Result<T, Error>;

/// How a front end names the arguments that the messages of a job mention.
#[derive(Debug, Clone, Copy)]
pub struct Names {
    /// Before the output folder's path: `"--out "` (CLI), `"out="` (Python).
    pub out: &'static str,
    /// The resume switch: `"--resume"`, `"resume"`.
    pub resume: &'static str,
    /// Before a format's name: `"--format "`, `"format="`.
    pub format: &'static str,
    /// Python's keyword arguments (`run=5`) rather than the CLI's flags
    /// (`--run 5`): how [`Names::arg`] spells the others.
    pub python: bool,
}

impl Names {
    /// The CLI's flags.
    pub const CLI: Names = Names {
        out: "--out ",
        resume: "--resume",
        format: "--format ",
        python: false,
    };
    /// The Python package's keyword arguments.
    pub const PYTHON: Names = Names {
        out: "out=",
        resume: "resume",
        format: "format=",
        python: true,
    };

    /// The argument `name` (the CLI's flag name, `lane-keeping`) with its
    /// value, as the front end spells it: `--run 5` or `run=5`.
    pub fn arg(&self, name: &str, value: impl std::fmt::Display) -> String {
        if self.python {
            format!("{}={value}", name.replace('-', "_"))
        } else {
            format!("--{name} {value}")
        }
    }

    /// The argument `name` alone: `--point` or `point`.
    pub fn flag(&self, name: &str) -> String {
        if self.python {
            name.replace('-', "_")
        } else {
            format!("--{name}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_front_end_spells_its_arguments() {
        assert_eq!(Names::CLI.arg("run", 5), "--run 5");
        assert_eq!(Names::PYTHON.arg("run", 5), "run=5");
        assert_eq!(Names::CLI.flag("lane-keeping"), "--lane-keeping");
        assert_eq!(Names::PYTHON.flag("lane-keeping"), "lane_keeping");
        assert_eq!(Names::PYTHON.arg("calibrate-s", 0.5), "calibrate_s=0.5");
    }

    #[test]
    fn gpu_failures_exit_with_1_and_keep_their_message() {
        use GpuFailure::*;
        for kind in [
            Adapter, Device, Shader, Kernel, Buffer, Dispatch, Readback, Batch,
        ] {
            let e = Error::gpu(kind, "what failed");
            assert_eq!(e.exit_code(), 1, "{kind:?}");
            assert_eq!(e.to_string(), "what failed");
            assert!(matches!(e, Error::Gpu { kind: k, .. } if k == kind));
        }
    }
}
