//! docs/architecture.md's layering, checked: every library crate depends only
//! on the crates below it in the diagram, the solver libraries stay inside
//! nmpc-core, the runner-only crates stay out of the libraries, and no
//! library crate touches the file system.

use std::collections::{BTreeMap, BTreeSet};

mod common;
use common::root;

/// The workspace crates each library crate may depend on (normal
/// dependencies), as drawn in docs/architecture.md.
const ALLOWED: &[(&str, &[&str])] = &[
    ("biped-model", &[]),
    ("traj-gen", &["biped-model"]),
    ("ndo", &["biped-model"]),
    ("nmpc-core", &["biped-model"]),
    (
        "biped-control",
        &["biped-model", "traj-gen", "nmpc-core", "ndo"],
    ),
    (
        "walker-sim",
        &[
            "biped-model",
            "traj-gen",
            "nmpc-core",
            "ndo",
            "biped-control",
        ],
    ),
    ("test-support", &["biped-model"]),
];

/// External crates only nmpc-core may use (its backends).
const SOLVER_LIBS: &[&str] = &["clarabel", "nlopt", "faer"];

/// External crates only the runner (and benches) may use.
const RUNNER_ONLY: &[&str] = &["clap", "plotters", "indicatif", "rayon", "csv", "criterion"];

/// `name → [(dependency, kind)]` of every workspace package, from `cargo metadata`.
fn dependencies() -> BTreeMap<String, Vec<(String, Option<String>)>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| {
                    (
                        d["name"].as_str().unwrap().to_string(),
                        d["kind"].as_str().map(str::to_string),
                    )
                })
                .collect();
            (p["name"].as_str().unwrap().to_string(), deps)
        })
        .collect()
}

#[test]
fn library_crates_depend_only_on_the_layers_below_them() {
    let all = dependencies();
    let workspace: BTreeSet<&str> = all.keys().map(String::as_str).collect();
    for (name, allowed) in ALLOWED {
        let deps = all
            .get(*name)
            .unwrap_or_else(|| panic!("{name} is in the diagram but not in the workspace"));
        for (d, kind) in deps {
            let normal = kind.is_none();
            if workspace.contains(d.as_str()) && normal {
                assert!(
                    allowed.contains(&d.as_str()),
                    "{name} depends on {d}, which docs/architecture.md does not allow"
                );
            }
            if normal && SOLVER_LIBS.contains(&d.as_str()) {
                assert_eq!(*name, "nmpc-core", "{name} uses the solver library {d}");
            }
            if normal && RUNNER_ONLY.contains(&d.as_str()) {
                panic!("library crate {name} depends on the runner-only crate {d}");
            }
        }
    }
}

#[test]
fn every_library_crate_is_in_the_diagram() {
    let all = dependencies();
    let drawn: BTreeSet<&str> = ALLOWED.iter().map(|(n, _)| *n).collect();
    // front ends (runner, benches, the Python binding) sit above everything
    let front_ends = ["xtask", "benches", "biped-py"];
    for name in all.keys() {
        assert!(
            drawn.contains(name.as_str()) || front_ends.contains(&name.as_str()),
            "crate {name} is not in docs/architecture.md's layering (add it there and here)"
        );
    }
}

/// Rust sources below `dir`.
fn sources(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn library_crates_touch_no_files() {
    for (name, _) in ALLOWED {
        let mut files = Vec::new();
        sources(&root().join("crates").join(name).join("src"), &mut files);
        assert!(!files.is_empty(), "{name}: no sources found");
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            // unit tests may read their fixtures
            let text: String = text
                .lines()
                .take_while(|l| !(l.starts_with("#[cfg(") && l.contains("test")))
                .collect::<Vec<_>>()
                .join("\n");
            for needle in ["std::fs", "File::open", "File::create"] {
                assert!(
                    !text.contains(needle),
                    "{} uses {needle}: only the runner reads and writes files",
                    f.display()
                );
            }
        }
    }
}

/// Text files of the project below `dir` (sources, docs, scenarios, manifests).
fn text_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if !name.starts_with('.') && name != "target" && name != "golden" {
                text_files(&p, out);
            }
        } else if ["rs", "md", "ron", "toml", "sh", "py"]
            .iter()
            .any(|x| name.ends_with(&format!(".{x}")))
        {
            out.push(p);
        }
    }
}

#[test]
fn the_project_names_no_absolute_machine_path() {
    let mut files = Vec::new();
    text_files(&root(), &mut files);
    assert!(files.len() > 20);
    // built from pieces so that this file does not match itself
    let needles = [
        ["/", "work/"].concat(),
        ["/", "root/"].concat(),
        ["/", "home/"].concat(),
    ];
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        for n in &needles {
            assert!(
                !text.contains(n.as_str()),
                "{} names an absolute machine path ({n}…); name paths relative to the checkout",
                f.display()
            );
        }
    }
}
