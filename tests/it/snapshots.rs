//! Snapshots of the text outputs (`info`, `diff`, `eval` and the paper report's tables): the
//! whole text, not `contains` checks. A deliberate change is reviewed and accepted with
//! `INSTA_UPDATE=always cargo test` (or `cargo insta review`); the snapshot files are in
//! `tests/it/snapshots/`.

use crate::cli::uwhunt;
use crate::{repo, scratch};

fn stdout_of(args: &[&str], code: i32) -> String {
    let dir = scratch(&format!("snap-{}", args[0]));
    let o = uwhunt(args, &dir);
    assert_eq!(
        o.status.code(),
        Some(code),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn golden(name: &str) -> String {
    repo()
        .join("recordings")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn info_text() {
    let g = golden("acoustic-disturbed.mcap");
    let text = stdout_of(&["info", &g], 0).replace(&g, "recordings/acoustic-disturbed.mcap");
    insta::assert_snapshot!("info_acoustic_disturbed", text);
}

#[test]
fn diff_text() {
    let (a, b) = (golden("none.mcap"), golden("acoustic-disturbed.mcap"));
    let text = stdout_of(&["diff", &a, &b], 1);
    insta::assert_snapshot!("diff_none_vs_acoustic_disturbed", text);
}

#[test]
fn eval_text() {
    let text = stdout_of(
        &[
            "eval",
            "--hunters",
            "pursuit",
            "--target",
            "flee",
            "--episodes",
            "6",
            "--vs",
            "random",
        ],
        0,
    );
    insta::assert_snapshot!("eval_pursuit_vs_flee", text);
}

/// The report of a tiny grid (2 seeds, one level, the paper preset on a small network): its
/// tables, claims and sections as text.
#[test]
fn paper_report_text() {
    let dir = scratch("snap-paper");
    let args = crate::with_sets(
        vec![
            "paper",
            "--seeds",
            "2",
            "--episodes",
            "3",
            "--levels",
            "0",
            "--eval-episodes",
            "3",
            "--out",
            "p",
        ],
        crate::SMALL_NET_SETS,
    );
    let o = uwhunt(&args, &dir);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(dir.join("p/report.md")).expect("report.md");
    insta::assert_snapshot!("paper_report_md", md);
}
