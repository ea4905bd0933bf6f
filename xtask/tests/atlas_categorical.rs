//! Categorical atlas axes (`values: Ron([...])`, a field that is not a
//! number): bad literals and misuse are refused before any run naming the
//! axis and the value; a run over the push point writes the literal into
//! atlas.csv, the two points differ, and a cell's `walk --set` command with
//! the literal repeats its run bit for bit.

mod atlas_util;
use atlas_util::*;

/// paper-push.ron, 2-step walks, a 150 N forward push of 0.2 s from 0.6 s,
/// riccati-rti 10x5, NDO on; `axes` and `extra` spliced in.
fn push_spec(axes: &str, extra: &str) -> String {
    format!(
        r#"Atlas(
    name: "push-point",
    scenario: "{}",
    fixed: [
        (path: "gait.steps", value: 2),
        (path: "plant.pushes[0].start", value: 0.6),
        (path: "plant.pushes[0].force[0]", value: 150.0),
    ],
    axes: [{axes}],
    ndo: [true],
    backends: ["riccati-rti"],
    horizons: ["10x5"],
    {extra}
)"#,
        root().join("scenarios/paper-push.ron").display()
    )
}

const POINT: &str = r#"(path: "plant.pushes[0].point", values: Ron(["Hip", "TrunkTop"]))"#;

#[test]
fn bad_categorical_axes_are_refused_before_any_run_naming_axis_and_value() {
    let d = tmp("cat-bad");
    let cases = [
        (
            push_spec(
                r#"(path: "plant.pushes[0].point", values: Ron(["Hip", "Knee"]))"#,
                "",
            ),
            vec!["plant.pushes[0].point = Knee", "`Knee`", "TrunkTop"],
        ),
        (
            push_spec(
                r#"(path: "plant.mismatch.trunk_mass", values: Ron(["heavy"]))"#,
                "",
            ),
            vec!["`plant.mismatch.trunk_mass` is a number"],
        ),
        (
            push_spec(
                r#"(path: "plant.pushes[0].point", values: Ron(["Hip", "Hip"]))"#,
                "",
            ),
            vec!["`Hip` appears twice"],
        ),
        (
            push_spec(r#"(path: "plant.pushes[0].point", values: Ron([]))"#, ""),
            vec!["plant.pushes[0].point", "empty"],
        ),
        (
            push_spec(
                r#"(path: "plant.pushes[0].point", values: Ron(["Hip"]), of_step: Some(1))"#,
                "",
            ),
            vec!["of_step"],
        ),
        (
            push_spec(
                r#"(path: "plant.pushes[0].point", values: Ron(["Hip(", "TrunkTop"]))"#,
                "",
            ),
            vec!["plant.pushes[0].point", "RON literal `Hip(`"],
        ),
        (
            push_spec(
                &format!(
                    r#"{POINT}, (path: "plant.mismatch.trunk_mass", values: Range(from: 0.8, to: 1.2))"#
                ),
                "design: LatinHypercube(samples: 4, seed: 1),",
            ),
            vec!["plant.pushes[0].point", "categorical", "LatinHypercube"],
        ),
    ];
    for (i, (spec, needles)) in cases.iter().enumerate() {
        assert_refused(&d, i, spec, needles);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_push_point_as_an_axis_gives_two_different_rows_and_a_repeatable_command() {
    let d = tmp("cat-run");
    // one axis: the page has a one-row map of it, with clickable cells
    let spec = write(&d, "point.ron", &push_spec(POINT, ""));
    let out = d.join("out");
    let o = atlas(&spec, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = csv_without_timing(&out);
    assert_eq!(rows.len(), 1 + 2);
    let col = |n: &str| rows[0].iter().position(|h| h == n).unwrap();
    let p = col("plant.pushes[0].point");
    assert_eq!((&*rows[1][p], &*rows[2][p]), ("Hip", "TrunkTop"));
    // the same push at the trunk top is another disturbance
    let rms = |r: usize| rows[r][col("rms_deg")].clone();
    let max = |r: usize| rows[r][col("max_deg")].clone();
    assert!(
        rms(1) != rms(2) && max(1) != max(2),
        "Hip and TrunkTop gave the same row: {:?}",
        rows
    );
    // the page and the maps label the axis by its literals
    let html = std::fs::read_to_string(out.join("atlas.html")).unwrap();
    assert!(html.contains(">TrunkTop</text>") && html.contains(">Hip</text>"));
    // the walk command of the TrunkTop run sets the literal and repeats it
    let cmd = html
        .split("data-cmd=\"")
        .skip(1)
        .flat_map(|b| b[..b.find('"').unwrap()].lines())
        .find(|l| l.starts_with("cargo xtask walk") && l.contains("point=TrunkTop"))
        .expect("a walk command with the TrunkTop literal")
        .to_string();
    let mut args: Vec<String> = cmd
        .split(' ')
        .skip(2)
        .map(|w| w.trim_matches('\'').to_string())
        .collect();
    let o = args.iter().position(|a| a == "--out").unwrap();
    args[o + 1] = d.join("walk").display().to_string();
    args.extend(["--quiet", "--no-compare", "--no-report"].map(String::from));
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let w = xtask(&a, &root());
    assert!(w.status.success(), "{}", String::from_utf8_lossy(&w.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("walk/summary.json")).unwrap())
            .unwrap();
    let r: f64 = rms(2).parse().unwrap();
    assert_eq!(
        s["rms_tracking_error_deg_all"].as_f64().unwrap().to_bits(),
        r.to_bits()
    );
    assert_eq!(s["status"].as_str().unwrap(), rows[2][col("status")]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn walk_set_takes_a_literal_and_names_a_bad_one() {
    let d = tmp("cat-walk");
    let out = d.join("w");
    let r = xtask(
        &[
            "walk",
            "--scenario",
            "scenarios/paper-push.ron",
            "--set",
            "plant.pushes[0].point=Elbow",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        &root(),
    );
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`plant.pushes[0].point` = `Elbow`") && err.contains("Hip"),
        "{err}"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}
