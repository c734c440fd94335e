//! `platoon completions SHELL` and `platoon man [COMMAND...]`.

use clap::CommandFactory;
use platoon::Error;
use std::io::Write;

#[derive(clap::Args, Debug)]
pub struct CompletionsArgs {
    /// The shell to write the completion script for.
    shell: clap_complete::Shell,
}

#[derive(clap::Args, Debug)]
pub struct ManArgs {
    /// A subcommand's page instead of the top-level one, e.g. `campaign run`.
    #[arg(value_name = "COMMAND")]
    command: Vec<String>,
}

fn stdout_err(e: std::io::Error) -> Error {
    Error::io("writing to stdout", e)
}

pub fn completions(a: CompletionsArgs) -> Result<(), Error> {
    let mut cmd = super::Cli::command();
    let mut buf = Vec::new();
    clap_complete::generate(a.shell, &mut cmd, "platoon", &mut buf);
    std::io::stdout().write_all(&buf).map_err(stdout_err)
}

pub fn man(a: ManArgs) -> Result<(), Error> {
    let mut cmd = super::Cli::command();
    cmd.build();
    let mut name = String::from("platoon");
    for part in &a.command {
        let sub = cmd
            .get_subcommands()
            .find(|c| c.get_name() == part.as_str())
            .cloned()
            .ok_or_else(|| {
                let known: Vec<&str> = cmd.get_subcommands().map(|c| c.get_name()).collect();
                Error::usage(format!(
                    "man: {name} has no subcommand {part:?}: expected one of {}",
                    if known.is_empty() {
                        "none (it has no subcommands)".to_string()
                    } else {
                        known.join(", ")
                    }
                ))
            })?;
        name = format!("{name}-{part}");
        // clap names are 'static without its `string` feature; one page per process
        let leaked: &'static str = Box::leak(name.clone().into_boxed_str());
        cmd = sub.name(leaked);
    }
    let mut buf = Vec::new();
    clap_mangen::Man::new(cmd)
        .render(&mut buf)
        .map_err(stdout_err)?;
    // EXIT STATUS, ENVIRONMENT and EXAMPLES where man-pages(7) puts them:
    // before VERSION and AUTHORS (clap_mangen's last sections), else last
    let mut page = String::from_utf8_lossy(&buf).into_owned();
    let at = ["\n.SH VERSION\n", "\n.SH AUTHORS\n"]
        .iter()
        .filter_map(|h| page.find(h).map(|i| i + 1))
        .min()
        .unwrap_or(page.len());
    page.insert_str(at, MAN_SECTIONS);
    std::io::stdout()
        .write_all(page.as_bytes())
        .map_err(stdout_err)
}

/// The man pages' EXIT STATUS, ENVIRONMENT and EXAMPLES (roff; the same
/// on every page; docs/interface.md has the tables).
const MAN_SECTIONS: &str = r#".SH "EXIT STATUS"
.TP
\fB0\fR
success (also \-\-help, \-\-version)
.TP
\fB1\fR
any other failure (I/O error, GPU failure, a run that could not finish)
.TP
\fB2\fR
bad usage or a bad input file: the message names the flag, or the file, line and column, and what was expected; nothing is written
.TP
\fB130\fR
interrupted by Ctrl\-C; campaign run stops after the chunk under way and keeps its complete chunks for \-\-resume
.SH ENVIRONMENT
.TP
\fBSLURM_ARRAY_TASK_ID\fR, \fBSLURM_ARRAY_TASK_COUNT\fR, \fBSLURM_ARRAY_TASK_MIN\fR, \fBSLURM_ARRAY_TASK_MAX\fR
campaign run \-\-shard\-from\-env: the shard of a Slurm array task
.TP
\fBJOB_COMPLETION_INDEX\fR
campaign run \-\-shard\-from\-env (no Slurm id set): the 0\-based index of a Kubernetes Indexed Job
.TP
\fBWGPU_ADAPTER_NAME\fR
the GPU backend, bench, devices: the adapter whose name contains it (case\-insensitive)
.TP
\fBWGPU_BACKEND\fR
the same: the graphics APIs searched (vulkan, gl, metal, dx12)
.TP
\fBRAYON_NUM_THREADS\fR
campaign run without \-\-threads: the CPU backend's thread count
.TP
\fBPLATOON_FMU_LIB\fR
fmu export: the FMU's shared library (default: libplatoon_fmu.so beside the platoon executable)
.SH EXAMPLES
.nf
platoon scenario faulty \-\-out out/faulty
platoon campaign validate campaigns/quick.toml
platoon campaign run campaigns/quick.toml \-\-out out/quick
platoon campaign run campaigns/policies.toml \-o out/policies \-j 8
platoon campaign replay out/quick \-\-run 3 \-\-policy paper \-\-out out/run3
platoon campaign merge out/shard1 out/shard2 \-\-out out/whole
platoon man campaign run
.fi
"#;
