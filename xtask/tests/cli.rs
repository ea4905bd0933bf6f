//! Flag values are parsed by clap: every subcommand that takes a backend
//! lists all of them in `--help`, and a bad value is a usage error (exit
//! code 2) that names the flag and the accepted values.

mod common;
use common::{stderr, stdout, xtask};

const BACKENDS: [&str; 5] = ["sqp", "sqp-rti", "riccati", "riccati-rti", "slsqp"];

/// The `--backend` / `--backends` block of a `--help` text (up to the next flag).
fn backend_help(help: &str, flag: &str) -> String {
    let start = help
        .find(&format!("{flag} <"))
        .unwrap_or_else(|| panic!("no {flag} in:\n{help}"));
    let rest = &help[start + flag.len()..];
    let end = rest.find("\n      --").unwrap_or(rest.len());
    rest[..end].to_string()
}

#[test]
fn help_lists_every_backend() {
    for (cmd, flag) in [
        ("walk", "--backend"),
        ("ocp", "--backend"),
        ("solve", "--backend"),
        ("sweep", "--backends"),
    ] {
        let o = xtask(&[cmd, "--help"]);
        assert!(o.status.success(), "{cmd} --help: {}", stderr(&o));
        let block = backend_help(&stdout(&o), flag);
        for b in BACKENDS {
            assert!(
                block.contains(&format!("- {b}:")),
                "`{cmd} --help` does not list backend `{b}` under {flag}:\n{block}"
            );
        }
    }
}

#[test]
fn an_unknown_backend_is_a_usage_error_naming_the_accepted_values() {
    for args in [
        &["walk", "--backend", "nonsense"][..],
        &["solve", "--ocp", "x.json", "--backend", "nonsense"],
        &["sweep", "--backends", "sqp,nonsense"],
    ] {
        let o = xtask(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains("'nonsense'"), "{args:?}: {e}");
        assert!(
            e.contains(&format!("'{}", args[args.len() - 2])),
            "{args:?}: {e}"
        );
        assert!(
            e.contains("[possible values: sqp, sqp-rti, riccati, riccati-rti, slsqp]"),
            "{args:?}: {e}"
        );
    }
}

#[test]
fn bad_on_off_and_horizon_values_are_usage_errors_naming_the_flag() {
    for (args, needles) in [
        (
            &["walk", "--ndo", "maybe"][..],
            &["'--ndo", "[possible values: on, off]"][..],
        ),
        (
            &["sweep", "--ndo", "on,maybe"],
            &["'--ndo", "[possible values: on, off]"],
        ),
        (
            &["sweep", "--horizons", "20x10,10"],
            &["'--horizons", "NPxNC"],
        ),
        (
            &["ocp", "--at", "0.1", "--out", "x.json", "--horizon", "5x10"],
            &["'--horizon", "NP >= NC >= 1"],
        ),
        (&["sweep", "--shard", "3/2"], &["'--shard", "1 <= K <= N"]),
    ] {
        let o = xtask(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        for n in needles {
            assert!(e.contains(n), "{args:?}: no `{n}` in {e}");
        }
    }
}
