//! `initial_state: Periodic`: a scenario may start from its gait's own
//! periodic start of double support, resolved on load (and again after an
//! override of the gait), besides the explicit `(theta_deg, thetadot)`.

use biped_model::BipedModel;
use traj_gen::InitialState;
use walker_sim::{InitialStateSpec, Scenario, ScenarioError};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");
const PAPER_STATE: &str = "initial_state: (
        theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14),
        thetadot: (1.03, -0.16, 0.0, -1.09, 0.1),
    ),";

/// paper.ron with its `initial_state` replaced by `new` (and `gait_edit`
/// applied to the gait).
fn paper_with(new: &str, gait_edit: Option<(&str, &str)>) -> String {
    assert_eq!(PAPER.matches(PAPER_STATE).count(), 1);
    let mut t = PAPER.replacen(PAPER_STATE, &format!("initial_state: {new},"), 1);
    if let Some((old, new)) = gait_edit {
        assert_eq!(t.matches(old).count(), 1, "`{old}`");
        t = t.replacen(old, new, 1);
    }
    t
}

fn periodic_of(sc: &Scenario) -> InitialState {
    InitialState::periodic(&BipedModel::new(sc.model).unwrap(), &sc.gait).unwrap()
}

#[test]
fn both_spellings_parse_and_periodic_is_the_gaits_periodic_start() {
    let explicit = [
        "(theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14), thetadot: (0.5, 0.0, 0.0, -0.5, 0.0))",
        "InitialState(theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14), thetadot: (0.5, 0.0, 0.0, -0.5, 0.0))",
    ];
    for text in explicit {
        let sc = Scenario::from_ron(&paper_with(text, None), "t.ron").unwrap();
        assert_eq!(
            sc.initial_state.theta_deg,
            [1.18, -31.29, 0.0, -10.19, -28.14]
        );
        assert_eq!(sc.initial_state.thetadot, [0.5, 0.0, 0.0, -0.5, 0.0]);
        assert_eq!(
            sc.initial_state_spec(),
            InitialStateSpec::Explicit(sc.initial_state)
        );
    }
    // the paper's gait and a faster one: each gets its own start
    for gait in [None, Some(("step_period: 1.2", "step_period: 0.9"))] {
        let sc = Scenario::from_ron(&paper_with("Periodic", gait), "t.ron").unwrap();
        assert_eq!(sc.initial_state, periodic_of(&sc));
        assert_eq!(sc.initial_state_spec(), InitialStateSpec::Periodic);
        // not the file's old posture
        assert_ne!(sc.initial_state, InitialState::seed());
    }
    let a = Scenario::from_ron(&paper_with("Periodic", None), "t.ron").unwrap();
    let b = Scenario::from_ron(
        &paper_with("Periodic", Some(("step_period: 1.2", "step_period: 0.9"))),
        "t.ron",
    )
    .unwrap();
    assert_ne!(a.initial_state, b.initial_state);
}

#[test]
fn an_old_file_loads_as_before_and_is_written_back_explicit() {
    let sc = Scenario::from_ron(PAPER, "paper.ron").unwrap();
    assert_eq!(
        sc.initial_state.theta_deg,
        [1.18, -31.29, 0.0, -10.19, -28.14]
    );
    assert_eq!(sc.initial_state.thetadot, [1.03, -0.16, 0.0, -1.09, 0.1]);
    let text = sc.to_ron();
    assert!(text.contains("initial_state: InitialState("), "{text}");
    assert!(!text.contains("Periodic"), "{text}");
    assert_eq!(Scenario::from_ron(&text, "back.ron").unwrap(), sc);
}

#[test]
fn a_periodic_scenario_is_written_periodic_and_reads_back_bit_for_bit() {
    let sc = Scenario::from_ron(&paper_with("Periodic", None), "t.ron").unwrap();
    let text = sc.to_ron();
    assert!(text.contains("    initial_state: Periodic,"), "{text}");
    assert!(
        text.contains("// Periodic: resolved on load to theta_deg: ["),
        "{text}"
    );
    assert_eq!(Scenario::from_ron(&text, "back.ron").unwrap(), sc);
    // the JSON form (run.json, `walk --set`) too
    let v = serde_json::to_value(&sc).unwrap();
    assert_eq!(v["initial_state"], "Periodic");
    let back: Scenario = serde_json::from_value(v.clone()).unwrap();
    assert_eq!(back, sc);
    // a gait changed in the file form re-resolves the start
    let mut faster = v;
    faster["gait"]["step_period"] = serde_json::json!(0.9);
    let f: Scenario = serde_json::from_value(faster).unwrap();
    assert_eq!(f.gait.step_period, 0.9);
    assert_eq!(f.initial_state, periodic_of(&f));
    assert_ne!(f.initial_state, sc.initial_state);
    // a gait changed in code no longer matches: written back explicit
    let mut edited = sc.clone();
    edited.gait.step_period = 0.9;
    assert_eq!(
        edited.initial_state_spec(),
        InitialStateSpec::Explicit(sc.initial_state)
    );
    let again = Scenario::from_ron(&edited.to_ron(), "edited.ron").unwrap();
    assert_eq!(again.initial_state, sc.initial_state);
}

#[test]
fn a_gait_without_a_periodic_start_is_an_initial_state_error() {
    // legs of 0.63 m cannot reach a 1.5 m stance
    let text = paper_with("Periodic", Some(("step_length: 0.36", "step_length: 1.5")));
    match Scenario::from_ron(&text, "bad.ron") {
        Err(ScenarioError::Invalid { field, reason, .. }) => {
            assert_eq!(field, "initial_state");
            assert!(reason.contains("`Periodic`"), "{reason}");
            assert!(reason.contains("step_length"), "{reason}");
        }
        other => panic!("expected an initial_state error, got {other:?}"),
    }
    // through serde (walk --set, atlas overrides) the message names it too
    let ok = Scenario::from_ron(&paper_with("Periodic", None), "t.ron").unwrap();
    let mut v = serde_json::to_value(&ok).unwrap();
    v["gait"]["step_length"] = serde_json::json!(1.5);
    let e = serde_json::from_value::<Scenario>(v)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`initial_state`: `Periodic`"), "{e}");
    // the same gait with an explicit start is the gait's error
    let text = paper_with(
        "(theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14), thetadot: (1.03, -0.16, 0.0, -1.09, 0.1))",
        Some(("step_length: 0.36", "step_length: 1.5")),
    );
    let e = Scenario::from_ron(&text, "bad.ron").unwrap_err();
    assert!(
        matches!(e, ScenarioError::Invalid { ref field, .. } if field == "gait"),
        "{e}"
    );
}

#[test]
fn a_misspelt_keyword_names_the_field_and_the_two_forms() {
    for bad in ["Periodik", "(theta_deg: (0.0, 0.0, 0.0, 0.0, 0.0))"] {
        let e = Scenario::from_ron(&paper_with(bad, None), "bad.ron")
            .unwrap_err()
            .to_string();
        assert!(e.contains("initial_state"), "{bad}: {e}");
    }
    let e = Scenario::from_ron(&paper_with("Periodik", None), "bad.ron")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`Periodic` or `(theta_deg"), "{e}");
}
