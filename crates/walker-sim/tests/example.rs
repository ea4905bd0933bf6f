//! The library example (`examples/walk.rs`) walks the paper scenario.

#[path = "../examples/walk.rs"]
mod example;

use walker_sim::RunStatus;

#[test]
fn the_library_example_walks_the_paper_scenario() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper.ron");
    let s = example::walk(path).unwrap();
    assert_eq!(s.status, RunStatus::Completed, "{:?}", s.fall_reason);
    assert_eq!(s.steps_completed, s.steps_planned);
    assert!(s.rms_tracking_error_deg_all < 0.5, "{s:?}");
}

#[test]
fn the_library_example_names_a_missing_file() {
    let e = example::walk("no/such/scenario.ron").unwrap_err();
    assert!(e.to_string().contains("no/such/scenario.ron"), "{e}");
}
