//! The command line's errors and their exit codes.

/// What went wrong in a subcommand; each maps to an exit code of docs/CONVENTIONS.md.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input: a file that cannot be read or parsed, a field with a wrong value (exit code 2).
    #[error("{0}")]
    BadInput(String),
    /// Valid input, but the task could not be done (exit code 3).
    #[error("{0}")]
    Failed(String),
    /// Standard output was closed by its reader (`servograsp ... | head -1`): the command stops quietly with
    /// exit code 0, as Unix tools do.
    #[error("standard output closed")]
    OutputClosed,
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::Failed(_) => 3,
            CliError::OutputClosed => 0,
        }
    }

    /// A bad-input error naming a field.
    pub fn field(field: &str, what: impl std::fmt::Display) -> Self {
        CliError::BadInput(format!("field `{field}`: {what}"))
    }

    /// The one line printed on standard error (none when the output was closed): line breaks of a wrapped
    /// message are joined so that the error stays on one line, and serde's Rust type names are replaced by
    /// plain words (`crate::messages::plain_serde_message`) whatever path the message took.
    pub fn line(&self) -> Option<String> {
        match self {
            CliError::OutputClosed => None,
            e => {
                let text = crate::messages::plain_serde_message(&e.to_string());
                let parts: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
                Some(format!("servograsp: {}", parts.join(" ")))
            }
        }
    }
}
