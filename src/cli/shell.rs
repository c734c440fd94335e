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
    std::io::stdout().write_all(&buf).map_err(stdout_err)
}
