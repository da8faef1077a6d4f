//! `slamboard account ...` and `slamboard team ...`: the account and team routes of a server
//! from the command line (token in `SLAMBOARD_TOKEN`; passwords from standard input, never
//! from flags). Each prints the server's JSON answer.

use std::io::BufRead;
use std::process::ExitCode;

use clap::Subcommand;
use serde_json::{Value, json};

use super::client::{CliResult, ServerArgs, block_on, json_or_error, runtime_error, token, usage};

/// `slamboard account`.
#[derive(Debug, clap::Args)]
pub struct AccountArgs {
    #[command(flatten)]
    pub server: ServerArgs,
    #[command(subcommand)]
    pub action: AccountAction,
}

/// What `slamboard account` does.
#[derive(Debug, Subcommand)]
pub enum AccountAction {
    /// Print the account: address (confirmed or not), notifications, team.
    Show,
    /// Change the e-mail address; standard input gives the current password (a line). The
    /// new address takes effect once the link mailed to it is opened; "" removes it at once.
    /// Every other session and token ends.
    Email { address: String },
    /// Choose the notifications (each `true` or `false`; what is not given is kept).
    Notify {
        #[arg(long)]
        results: Option<bool>,
        #[arg(long)]
        deadlines: Option<bool>,
        #[arg(long)]
        announcements: Option<bool>,
    },
    /// Confirm an address with the secret of its link (`/verify/<SECRET>`).
    Verify { secret: String },
    /// Ask for a password-reset link, mailed to the account's confirmed address (no token).
    ResetRequest { login: String },
    /// Set a new password with a reset link's secret; the password is read from standard input.
    Reset { secret: String },
    /// Change the password: standard input gives the current one, then the new one, a line
    /// each. Every other session and token ends.
    Password,
    /// End every session and revoke every API token, this one too.
    LogoutEverywhere,
    /// Delete the account (the password from standard input); needs --yes.
    Delete {
        #[arg(long)]
        yes: bool,
    },
}

/// `slamboard team`.
#[derive(Debug, clap::Args)]
pub struct TeamArgs {
    #[command(flatten)]
    pub server: ServerArgs,
    #[command(subcommand)]
    pub action: TeamAction,
}

/// What `slamboard team` does.
#[derive(Debug, Subcommand)]
pub enum TeamAction {
    /// Print the team: members, captain, invitation code.
    Show,
    /// Join the team of an invitation code (for an account without a team).
    Join { code: String },
    /// Leave the team; needs --yes.
    Leave {
        #[arg(long)]
        yes: bool,
    },
    /// Captain: hand the captaincy to a member.
    Captain { username: String },
    /// Captain: remove a member; needs --yes.
    Remove {
        username: String,
        #[arg(long)]
        yes: bool,
    },
    /// Captain: rename the team (it may wait for the organisers' approval).
    Rename { name: String },
    /// Captain: replace the invitation code (the old one stops working).
    NewInvite,
}

fn read_lines(n: usize) -> CliResult<Vec<String>> {
    let stdin = std::io::stdin();
    let lines: Vec<String> = stdin
        .lock()
        .lines()
        .take(n)
        .collect::<Result<_, _>>()
        .map_err(|e| runtime_error(format!("standard input: {e}")))?;
    if lines.len() < n {
        return Err(usage(format!(
            "give {n} line(s) on standard input (passwords never go on the command line)"
        )));
    }
    Ok(lines)
}

async fn call(
    server: &ServerArgs,
    method: reqwest::Method,
    path: &str,
    body: Option<Value>,
    with_token: bool,
) -> CliResult<()> {
    let url = server.url(path);
    let mut req = server.bounded(server.client()?.request(method, &url));
    if with_token {
        req = req.bearer_auth(token()?);
    }
    if let Some(b) = body {
        req = req.json(&b);
    }
    let resp = req.send().await.map_err(|e| server.failed(&url, &e))?;
    let v = json_or_error(resp).await?;
    println!(
        "{}",
        serde_json::to_string_pretty(&v).unwrap_or_else(|_| v.to_string())
    );
    Ok(())
}

fn confirmed(yes: bool, what: &str) -> CliResult<()> {
    if yes {
        Ok(())
    } else {
        Err(usage(format!(
            "this would {what}; run it again with --yes to do it"
        )))
    }
}

/// Runs `slamboard account ...`.
pub fn account(args: AccountArgs) -> ExitCode {
    use reqwest::Method;
    block_on(async move {
        let s = &args.server;
        match args.action {
            AccountAction::Show => call(s, Method::GET, "/api/v1/account", None, true).await,
            AccountAction::Email { address } => {
                let password = read_lines(1)?.remove(0);
                let body = json!({"email": address, "current_password": password});
                call(s, Method::PATCH, "/api/v1/account", Some(body), true).await
            }
            AccountAction::Notify {
                results,
                deadlines,
                announcements,
            } => {
                // What is not given is kept: read the current choices first.
                let url = s.url("/api/v1/account");
                let token = token()?;
                let now =
                    s.get_json(&s.client()?, &url, Some(&token)).await?["notifications"].clone();
                let pick = |given: Option<bool>, k: &str| {
                    given.unwrap_or_else(|| now[k].as_bool().unwrap_or(false))
                };
                let body = json!({"notifications": {
                    "results": pick(results, "results"),
                    "deadlines": pick(deadlines, "deadlines"),
                    "announcements": pick(announcements, "announcements"),
                }});
                call(s, Method::PATCH, "/api/v1/account", Some(body), true).await
            }
            AccountAction::Verify { secret } => {
                let body = json!({"token": secret});
                call(s, Method::POST, "/api/v1/account/verify", Some(body), false).await
            }
            AccountAction::ResetRequest { login } => {
                let body = json!({"login": login});
                let path = "/api/v1/account/password-reset";
                call(s, Method::POST, path, Some(body), false).await
            }
            AccountAction::Reset { secret } => {
                let new = read_lines(1)?.remove(0);
                let body = json!({"token": secret, "new_password": new});
                let path = "/api/v1/account/password-reset/confirm";
                call(s, Method::POST, path, Some(body), false).await
            }
            AccountAction::Password => {
                let lines = read_lines(2)?;
                let body = json!({"current_password": lines[0], "new_password": lines[1]});
                call(
                    s,
                    Method::POST,
                    "/api/v1/account/password",
                    Some(body),
                    true,
                )
                .await
            }
            AccountAction::LogoutEverywhere => {
                let path = "/api/v1/account/logout-everywhere";
                call(s, Method::POST, path, None, true).await
            }
            AccountAction::Delete { yes } => {
                confirmed(yes, "delete the account")?;
                let body = json!({"password": read_lines(1)?.remove(0)});
                call(s, Method::POST, "/api/v1/account/delete", Some(body), true).await
            }
        }
    })
}

/// Runs `slamboard team ...`.
pub fn team(args: TeamArgs) -> ExitCode {
    use reqwest::Method;
    block_on(async move {
        let s = &args.server;
        match args.action {
            TeamAction::Show => call(s, Method::GET, "/api/v1/team", None, true).await,
            TeamAction::Join { code } => {
                let body = json!({"invite": code});
                call(s, Method::POST, "/api/v1/team/join", Some(body), true).await
            }
            TeamAction::Leave { yes } => {
                confirmed(yes, "take you out of the team")?;
                call(s, Method::POST, "/api/v1/team/leave", None, true).await
            }
            TeamAction::Captain { username } => {
                let body = json!({"username": username});
                call(s, Method::POST, "/api/v1/team/captain", Some(body), true).await
            }
            TeamAction::Remove { username, yes } => {
                confirmed(yes, &format!("remove {username} from the team"))?;
                let path = format!("/api/v1/team/members/{username}");
                call(s, Method::DELETE, &path, None, true).await
            }
            TeamAction::Rename { name } => {
                let body = json!({"name": name});
                call(s, Method::PATCH, "/api/v1/team", Some(body), true).await
            }
            TeamAction::NewInvite => call(s, Method::POST, "/api/v1/team/invite", None, true).await,
        }
    })
}
