//! The book's reference pages that are generated from the clap definition
//! (`docs/src/reference/cli.md` and `docs/src/reference/configuration.md`), so that the book
//! says what the binary takes: a test fails when a page differs from what this writes, and
//! `SLAMBOARD_BLESS=1` writes it.

use std::collections::BTreeMap;
use std::fmt::Write;

use clap::{Arg, Command, CommandFactory};

use super::Cli;

const GENERATED: &str = "<!-- Generated from the binary's clap definition by server/src/cli/reference.rs: \
edit the doc comments there, then run `SLAMBOARD_BLESS=1 cargo test -p slamboard-server --lib reference`. -->\n";

/// One line of a Markdown table cell: no line breaks, `|` escaped, and `<` `>` outside code
/// spans written as entities (`<sequence>.<ext>` is text, not an HTML tag).
fn cell(text: &str) -> String {
    let line = text.split_whitespace().collect::<Vec<_>>().join(" ");
    line.split('`')
        .enumerate()
        .map(|(i, part)| {
            if i % 2 == 0 {
                part.replace('<', "&lt;").replace('>', "&gt;")
            } else {
                part.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("`")
        .replace('|', "\\|")
}

fn shown_args(cmd: &Command) -> impl Iterator<Item = &Arg> {
    cmd.get_arguments()
        .filter(|a| !a.is_hide_set() && !matches!(a.get_id().as_str(), "help" | "version"))
}

fn flag(arg: &Arg) -> String {
    match (arg.get_long(), arg.get_short()) {
        (Some(long), Some(short)) => format!("`-{short}`, `--{long}`"),
        (Some(long), None) => format!("`--{long}`"),
        (None, Some(short)) => format!("`-{short}`"),
        (None, None) => format!("`<{}>`", arg.get_id().as_str().to_uppercase()),
    }
}

fn default_of(arg: &Arg) -> String {
    // The one default computed where the command runs (`<hostname>-<pid>`).
    if arg.get_id() == "worker_name" {
        return "`<hostname>-<pid>`".to_owned();
    }
    let values: Vec<String> = arg
        .get_default_values()
        .iter()
        .map(|v| v.to_string_lossy().into_owned())
        .collect();
    if values.is_empty() || arg.is_hide_default_value_set() {
        String::new()
    } else if values.iter().all(String::is_empty) {
        "empty".to_owned()
    } else {
        format!("`{}`", values.join(","))
    }
}

fn env_of(arg: &Arg) -> String {
    arg.get_env()
        .map(|e| format!("`{}`", e.to_string_lossy()))
        .unwrap_or_default()
}

fn help_of(arg: &Arg) -> String {
    arg.get_long_help()
        .or_else(|| arg.get_help())
        .map(|h| cell(&h.to_string()))
        .unwrap_or_default()
}

fn about_of(cmd: &Command) -> String {
    cmd.get_long_about()
        .or_else(|| cmd.get_about())
        .map(|h| h.to_string())
        .unwrap_or_default()
}

/// The subcommands a reader may use (not clap's own `help`).
fn subcommands(cmd: &Command) -> impl Iterator<Item = &Command> {
    cmd.get_subcommands()
        .filter(|s| !s.is_hide_set() && s.get_name() != "help")
}

/// Every command below `cmd` (itself first) with its full name.
fn walk<'a>(cmd: &'a Command, name: String, out: &mut Vec<(String, &'a Command)>) {
    out.push((name.clone(), cmd));
    for sub in subcommands(cmd) {
        walk(sub, format!("{name} {}", sub.get_name()), out);
    }
}

fn commands() -> Vec<(String, Command)> {
    let mut root = Cli::command();
    root.build();
    let mut found = Vec::new();
    walk(&root, "slamboard".to_owned(), &mut found);
    found
        .into_iter()
        .map(|(name, cmd)| (name, cmd.clone()))
        .collect()
}

/// `docs/src/reference/cli.md`: every command with its text and every option with its
/// environment variable and default.
pub fn cli_markdown() -> String {
    let mut out = String::from("# Command-line reference\n\n");
    out.push_str(GENERATED);
    out.push_str(
        "\nEvery command of the `slamboard` binary, as `--help` gives it. An option with an \
environment variable may be given either way; the flag wins.\n",
    );
    for (name, cmd) in commands() {
        let _ = write!(out, "\n## `{name}`\n\n");
        let about = about_of(&cmd);
        if !about.is_empty() {
            let _ = writeln!(out, "{}\n", about.trim());
        }
        let args: Vec<&Arg> = shown_args(&cmd).collect();
        if !args.is_empty() {
            out.push_str("| option | environment | default | what |\n|---|---|---|---|\n");
            for arg in args {
                let _ = writeln!(
                    out,
                    "| {} | {} | {} | {} |",
                    flag(arg),
                    env_of(arg),
                    default_of(arg),
                    help_of(arg)
                );
            }
        }
        let subs: Vec<&str> = subcommands(&cmd).map(Command::get_name).collect();
        if !subs.is_empty() {
            let _ = writeln!(
                out,
                "\nSubcommands: {}.",
                subs.iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        if name == "slamboard" {
            let _ = write!(out, "\n```text\n{}```\n", super::EXIT_CODES);
        }
    }
    out
}

/// `docs/src/reference/configuration.md`: every setting that has an environment variable,
/// once, with the commands that read it.
pub fn configuration_markdown() -> String {
    let mut settings: BTreeMap<String, (String, String, String, Vec<String>)> = BTreeMap::new();
    for (name, cmd) in commands() {
        for arg in shown_args(&cmd) {
            let env = env_of(arg);
            if env.is_empty() {
                continue;
            }
            let entry = settings
                .entry(env)
                .or_insert_with(|| (flag(arg), default_of(arg), help_of(arg), Vec::new()));
            // By top-level command: `admin` stands for all of its subcommands.
            let top = name.split(' ').nth(1).unwrap_or("slamboard");
            let top = format!("`{top}`");
            if !entry.3.contains(&top) {
                entry.3.push(top);
            }
        }
    }
    let mut out = String::from("# Configuration\n\n");
    out.push_str(GENERATED);
    out.push_str(
        "\nslamboard has no configuration file: every setting is a command-line option and an \
environment variable (the flag wins), so a container or a systemd unit sets them in its \
environment. These are all of them, by variable.\n\n\
| variable | option | default | read by | what |\n|---|---|---|---|---|\n",
    );
    for (env, (flag, default, help, commands)) in settings {
        let _ = writeln!(
            out,
            "| {env} | {flag} | {default} | {} | {help} |",
            commands.join(", ")
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    fn page(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../docs/src/reference")
            .join(name)
    }

    /// The page is what the generator writes, or it is written with `SLAMBOARD_BLESS=1`.
    fn check(name: &str, expected: &str) {
        let path = page(name);
        if std::env::var_os("SLAMBOARD_BLESS").is_some() {
            std::fs::write(&path, expected).expect("the book's reference page is writable");
            return;
        }
        let found = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            found == expected,
            "{} differs from what the binary's definition gives; run `SLAMBOARD_BLESS=1 cargo test -p slamboard-server --lib reference` and commit it",
            path.display()
        );
    }

    #[test]
    fn the_books_cli_reference_is_the_binarys() {
        let page = super::cli_markdown();
        for needle in [
            "## `slamboard serve`",
            "## `slamboard admin create-organiser`",
            "`SLAMBOARD_DATABASE_URL`",
            "Exit codes:",
        ] {
            assert!(page.contains(needle), "{needle}");
        }
        check("cli.md", &page);
    }

    #[test]
    fn the_books_configuration_lists_every_environment_variable_once() {
        let page = super::configuration_markdown();
        let rows: Vec<&str> = page
            .lines()
            .filter(|l| l.starts_with("| `SLAMBOARD"))
            .collect();
        assert!(rows.len() >= 30, "{}", rows.len());
        let mut names: Vec<&str> = rows.iter().filter_map(|r| r.split('`').nth(1)).collect();
        let n = names.len();
        names.dedup();
        assert_eq!(names.len(), n, "each variable once");
        check("configuration.md", &page);
    }

    #[test]
    fn the_books_metrics_are_the_registrys() {
        let page = format!(
            "# Metrics\n\n{}\n`GET /metrics` (and a worker's `--metrics-bind`) serves these in the OpenMetrics text format:\n\n{}",
            super::GENERATED.replace(
                "server/src/cli/reference.rs: edit the doc comments there",
                "the metrics registry (server/src/metrics.rs): edit the descriptions there"
            ),
            crate::metrics::markdown_list()
        );
        assert!(
            page.lines()
                .filter(|l| l.starts_with("- `slamboard_"))
                .count()
                >= 10
        );
        check("metrics.md", &page);
    }
}
