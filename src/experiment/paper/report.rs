//! The report of a grid: every unit verified, the results merged in plan order, the tables,
//! the claims, the figures and the .rrd written.

use super::*;

/// A written report.
pub struct Report {
    pub md: String,
    pub json: String,
    pub dir: PathBuf,
    /// None without the `rerun` feature.
    pub rrd: Option<PathBuf>,
    pub runs: usize,
    pub cells: usize,
    pub seeds: usize,
    pub episodes: u32,
    /// A sweep's report (it has no .rrd).
    pub sweep: bool,
}

/// Reads every unit of the plan (each verified: present, complete, of this plan, intact) and
/// writes report.md, report.json, the figures and paper.rrd. A missing or bad unit is named
/// with its index and file, and nothing is written (exit 2).
pub fn report(dir: &Path, g: &Grid) -> Result<Report, PaperError> {
    if g.sweep.is_some() {
        return crate::experiment::sweep::report(dir, g);
    }
    let (units, curves, refs) = read_units(dir, g)?;
    let base = &g.base;
    let episodes = base.dqn.episodes;
    let seeds = &g.plan.seeds;
    let eval_episodes = g.plan.eval_episodes;
    let modified: Vec<SeedMetrics> = units
        .iter()
        .filter(|u| u.variant == "modified")
        .map(SeedMetrics::of)
        .collect();
    let claims = paper::judge(&modified);
    let rows = paper::rows(&units, &refs);
    let cond_rows = paper::condition_rows(&refs);
    // The figures, report.json and report.md appear together, report.md last, after paper.rrd.
    let mut files = crate::record::FileSet::default();
    let plots = write_plots((dir, &mut files), &g.cells, &units, &curves)?;
    let header = header(g);
    let md = paper::report_markdown(
        &header,
        &rows,
        &cond_rows,
        &claims,
        &plots,
        &[
            paper::pursuit_section(&units, &refs),
            paper::target_section(&units),
        ],
    );
    let po = PaperOutput {
        episodes,
        seeds: seeds.clone(),
        eval_episodes,
        config_digest: base.digest(),
        rows,
        conditions: cond_rows,
        claims,
        runs: units,
        references: refs,
    };
    let json =
        serde_json::to_string_pretty(&po).with_step(|| "cannot encode the results".to_string())?;
    add(&mut files, &dir.join("report.json"), json.as_bytes())?;
    add(&mut files, &dir.join("report.md"), md.as_bytes())?;
    let rrd = write_rrd(dir)?;
    files
        .commit()
        .with_step(|| format!("cannot write the report in {}", dir.display()))?;
    Ok(Report {
        md,
        json,
        dir: dir.to_path_buf(),
        rrd,
        runs: g.runs(),
        cells: g.cells.len(),
        seeds: seeds.len(),
        episodes,
        sweep: false,
    })
}

/// The results of a plan's units, in plan order: training runs, their curves, references.
pub(crate) type UnitsRead = (Vec<UnitResult>, Vec<Curve>, Vec<ReferenceResult>);

/// Every unit of the plan verified and its result read, in plan order: the training runs with
/// their curves, and the references. Any missing or bad unit is named, all of them at once.
pub(crate) fn read_units(dir: &Path, g: &Grid) -> Result<UnitsRead, PaperError> {
    let mut problems = Vec::new();
    let mut units = Vec::new();
    let mut curves = Vec::new();
    let mut refs = Vec::new();
    for u in &g.plan.units {
        let what = format!("unit {} ({})", u.index, u.name);
        match grid::unit_state_of(dir, u, &g.plan.program_version, &g.plan.source_digest) {
            UnitState::Complete(_) => {}
            UnitState::Missing => {
                problems.push(format!(
                    "{what}: missing: {} does not exist",
                    grid::unit_dir(dir, u).display()
                ));
                continue;
            }
            UnitState::Bad { file, why } => {
                problems.push(format!("{what}: bad: {file}: {why}"));
                continue;
            }
        }
        let bytes = grid::read_result(dir, u)?;
        let file = grid::unit_dir(dir, u).join(grid::RESULT_FILE);
        match rmp_serde::from_slice::<UnitOutput>(&bytes) {
            Ok(UnitOutput::Run { result, curve })
                if u.kind == UnitKind::Run && result.cell == u.cell && result.seed == u.seed =>
            {
                units.push(*result);
                curves.push(*curve);
            }
            Ok(UnitOutput::Reference(r)) if u.kind == UnitKind::Reference && r.seed == u.seed => {
                refs.push(*r)
            }
            Ok(_) => problems.push(format!(
                "{what}: bad: {}: the result is not of this unit",
                file.display()
            )),
            Err(e) => problems.push(format!(
                "{what}: bad: {}: the result does not decode: {e}",
                file.display()
            )),
        }
    }
    if !problems.is_empty() {
        return Err(PaperError::Units {
            problems,
            total: g.plan.units.len(),
            dir: dir.to_path_buf(),
        });
    }
    Ok((units, curves, refs))
}

/// The report's header: how the grid ran, the learner's settings and seeds, the target.
fn header(g: &Grid) -> String {
    let base = &g.base;
    let episodes = base.dqn.episodes;
    let seeds = &g.plan.seeds;
    let eval_episodes = g.plan.eval_episodes;
    let header = format!(
        "Each cell trains the DQN for {episodes} episodes on the paper scenario (base config {}) \
         with each of {} seed(s) ({}); seeds are shared across cells, so every comparison is \
         paired by seed. Every trained network, the untrained network of the same seed and \
         config, and the reference teams (pursuit, random turns) are evaluated greedily on \
         {} episodes with seed + {EVAL_SEED_OFFSET}; \"never learns\" is the same training run \
         with no gradient step (dqn.steps_per_slot = 0), so its curve shows what exploration \
         alone gives. Curves are smoothed by a trailing moving average of {} episodes. \
         Convergence: the windowed kappa ({}-episode windows, read at non-overlapping window \
         ends) shows a change that a hinge fit finds significant (sup-F above its 95 % quantile \
         for i.i.d. blocks); runs without one count as not converged, and runs of fewer than \
         {} windows are too short to test. `uwhunt paper` writes this file; the numbers are the \
         same at any --jobs, and from units run anywhere (`paper run`, merged by `paper report`).\n",
        base.digest(),
        seeds.len(),
        seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        eval_episodes,
        paper::SMOOTH_WINDOW,
        base.dqn.kappa_window,
        paper::CONVERGENCE_MIN_BLOCKS,
    );
    let tuning = crate::config::TUNING_SEEDS;
    let overlap: Vec<String> = seeds
        .iter()
        .filter(|s| tuning.contains(*s))
        .map(|s| s.to_string())
        .collect();
    let settings = match base.dqn.preset {
        crate::config::DqnPreset::Tuned => format!(
            "Learner settings: dqn.preset = \"tuned\", whose values were chosen on the tuning \
             seeds {}-{} (issue 11: selected on 1000-1003, checked on 1004-1009; issue 26: \
             model selection and the safety shield added on 1000-1009, checked on 1020-1029; \
             departures from Algorithm 1: see the README); report seeds: {}.{}",
            tuning.start(),
            tuning.end(),
            join(seeds),
            if overlap.is_empty() {
                " No report seed is a tuning seed.".to_string()
            } else {
                format!(
                    " **Warning: seeds {} are tuning seeds, so these numbers are not an \
                     out-of-sample report.**",
                    overlap.join(", ")
                )
            }
        ),
        crate::config::DqnPreset::Paper => format!(
            "Learner settings: dqn.preset = \"paper\" (SPEC 10's Algorithm 1); report seeds: {}.",
            join(seeds)
        ),
    };
    let target = if base.policy.target == TargetPolicyKind::Dqn {
        " The target learns (policy.target = \"dqn\"): every run trains its own target network \
         beside the hunters; the untrained network and pursuit are evaluated against each run's \
         trained target (section \"The learning target\"), while the per-condition reference \
         rows (pursuit, random turns) and the conditions face the scripted flee target."
    } else {
        ""
    };
    format!("{header}\n{settings}{target}\n")
}

/// The four Fig. 3 curve panels (reward and kappa, per delay model) as SVGs beside the report,
/// with the training capture rate per delay model and, when the target learned, the target's
/// reward; returns (title, file name) of each written.
pub(super) fn write_plots(
    (dir, files): (&Path, &mut crate::record::FileSet),
    grid: &[Cell],
    units: &[UnitResult],
    curves: &[Curve],
) -> Result<Vec<(String, String)>, PaperError> {
    let mut out = Vec::new();
    let mut levels: Vec<f64> = grid.iter().map(|c| c.tau_max_n).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    for (delay, panels) in [
        ("none", ["b", "c", "", ""]),
        ("acoustic", ["e", "f", "", ""]),
    ] {
        for (what, panel) in ["reward", "kappa", "capture", "target-reward"]
            .into_iter()
            .zip(panels)
        {
            let mut series = Vec::new();
            for cell in grid.iter().filter(|c| c.delay == delay) {
                let runs: Vec<&Curve> = units
                    .iter()
                    .zip(curves)
                    .filter(|(u, _)| u.cell == cell.name)
                    .map(|(_, c)| c)
                    .collect();
                let Some(first) = runs.first() else { continue };
                let pick = |c: &Curve| -> Option<Vec<f64>> {
                    match what {
                        "reward" => Some(c.reward.clone()),
                        "kappa" => Some(c.kappa.clone()),
                        "capture" => Some(c.capture.clone()),
                        _ => c.target_reward.clone(),
                    }
                };
                let Some(seeds) = runs.iter().map(|c| pick(c)).collect::<Option<Vec<_>>>() else {
                    continue;
                };
                let n = first.reward.len();
                let step = (units[0].training.episodes as usize)
                    .div_ceil(PLOT_POINTS)
                    .max(1);
                series.push(Series {
                    label: format!("tau {} N, {}", cell.tau_max_n, cell.variant),
                    color_index: levels
                        .iter()
                        .position(|l| *l == cell.tau_max_n)
                        .unwrap_or(0),
                    light: cell.variant == "baseline",
                    episodes: (0..n).map(|k| (k * step) as u32).collect(),
                    seeds,
                });
            }
            let (title, y) = panel_title(what, panel, delay);
            if let Some(svg) = panel_svg(&title, y, &series) {
                let file = format!("fig3-{what}-{delay}.svg");
                add(files, &dir.join(&file), svg.as_bytes())?;
                out.push((title, file));
            }
        }
    }
    Ok(out)
}

/// A curve panel's title and y-axis label.
fn panel_title(what: &str, panel: &str, delay: &str) -> (String, &'static str) {
    let band = "mean over seeds, band: their range";
    match what {
        "reward" => (
            format!("Fig. 3 ({panel}): episode reward, delay {delay} ({band})"),
            "reward (moving average of 100)",
        ),
        "kappa" => (
            format!("Fig. 3 ({panel}): consistency kappa, delay {delay} ({band})"),
            "cumulative kappa, tau-a (moving average of 100)",
        ),
        "capture" => (
            format!("Training capture rate, delay {delay} ({band})"),
            "capture rate, exploring (moving average of 100)",
        ),
        _ => (
            format!("The learning target's episode reward, delay {delay} ({band})"),
            "target reward (moving average of 100)",
        ),
    }
}

pub(super) fn join(seeds: &[u64]) -> String {
    seeds
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Adds `bytes` as `path` to a report's [`crate::record::FileSet`].
pub(crate) fn add(
    files: &mut crate::record::FileSet,
    path: &Path,
    bytes: &[u8],
) -> Result<(), PaperError> {
    files
        .add(path, bytes)
        .with_step(|| format!("cannot write {}", path.display()))
}

/// Writes `paper.rrd` from the cells' training recordings (needs the `rerun` feature).
#[cfg(feature = "rerun")]
pub fn write_rrd(dir: &Path) -> Result<Option<PathBuf>, PaperError> {
    let out = dir.join("paper.rrd");
    crate::export::paper::export_paper(dir, &out)
        .with_step(|| format!("cannot write {}", out.display()))?;
    Ok(Some(out))
}

/// Without the `rerun` feature there is no paper.rrd (`uwhunt export DIR` from a build with it
/// writes one).
#[cfg(not(feature = "rerun"))]
pub fn write_rrd(_dir: &Path) -> Result<Option<PathBuf>, PaperError> {
    Ok(None)
}
