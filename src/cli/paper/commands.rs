//! `paper plan | run | status`, the plain `paper`, and the report's printing.

use super::*;

pub(super) fn cmd_plan(args: &GridArgs, dir: &Path, json: bool) -> Result<()> {
    let g = args.plan()?;
    // Written first: a directory whose plan it may not replace refuses before the probe runs.
    let notes = write_plan(dir, &g)?;
    describe(&g, None);
    for note in notes {
        eprintln!("{note}");
    }
    let n = g.plan.units.len();
    let left: Vec<u32> = pending(dir, &g).iter().map(|(u, _)| u.index).collect();
    if json {
        let v = serde_json::json!({
            "plan": dir.join(grid::PLAN_FILE),
            "plan_digest": g.plan.plan_digest,
            "units": n,
            "runs": g.runs(),
            "references": n - g.runs(),
            "array": format!("0-{}", n - 1),
            "pending": grid::array_spec(&left),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else {
        outln!("{n}")?;
        eprintln!(
            "paper: wrote {} ({n} units, indices 0-{}; {} of them not complete)",
            dir.join(grid::PLAN_FILE).display(),
            n - 1,
            left.len()
        );
    }
    Ok(())
}

/// The environment variables an array task's index is read from, in order.
pub const INDEX_ENV: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

pub(super) fn cmd_run(
    dir: &Path,
    index: Option<u32>,
    expect: &ExpectPlan,
    json: bool,
) -> Result<()> {
    let g = Grid::read(dir)?;
    expect.check(dir, &g)?;
    let index = match index {
        Some(k) => k,
        None => {
            let Some((var, value)) = INDEX_ENV
                .iter()
                .find_map(|v| std::env::var(v).ok().map(|x| (*v, x)))
            else {
                anyhow::bail!(
                    "which unit? give --index K (0 to {}), or run as a Slurm array task \
                     (SLURM_ARRAY_TASK_ID) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX)",
                    g.plan.units.len() - 1
                );
            };
            value
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("{var}={value:?} is not a unit index"))?
        }
    };
    let Some(unit) = g.plan.units.get(index as usize) else {
        anyhow::bail!(
            "--index {index}: the plan in {} has {} units (indices 0 to {})",
            dir.display(),
            g.plan.units.len(),
            g.plan.units.len() - 1
        );
    };
    let bar = episode_bar(g.unit_episodes(unit));
    let wall = std::time::Instant::now();
    let ran = run_one(dir, &g, unit, &bar)?;
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    if json {
        let v = serde_json::json!({
            "index": index,
            "name": unit.name,
            "status": ran,
            "dir": grid::unit_dir(dir, unit),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else if ran == Ran::Ran {
        outln!(
            "unit {index} ({}): done in {wall_s:.1} s: {}",
            unit.name,
            grid::unit_dir(dir, unit).display()
        )?;
    } else {
        outln!(
            "unit {index} ({}): already complete in {}, nothing to do",
            unit.name,
            grid::unit_dir(dir, unit).display()
        )?;
    }
    Ok(())
}

pub(super) fn cmd_status(dir: &Path, pending_only: bool, json: bool) -> Result<()> {
    let g = Grid::read(dir)?;
    let states: Vec<(PlanUnit, UnitState)> = g
        .plan
        .units
        .iter()
        .map(|u| (u.clone(), grid::unit_state(dir, u)))
        .collect();
    let left: Vec<u32> = states
        .iter()
        .filter(|(_, s)| !matches!(s, UnitState::Complete(_)))
        .map(|(u, _)| u.index)
        .collect();
    if pending_only {
        outln!("{}", grid::array_spec(&left))?;
        return Ok(());
    }
    if json {
        let v: Vec<serde_json::Value> = states
            .iter()
            .map(|(u, s)| {
                serde_json::json!({
                    "index": u.index,
                    "name": u.name,
                    "kind": u.kind,
                    "state": match s {
                        UnitState::Complete(_) => "complete",
                        UnitState::Missing => "missing",
                        UnitState::Bad { .. } => "bad",
                    },
                    "problem": match s {
                        UnitState::Bad { file, why } => Some(format!("{file}: {why}")),
                        _ => None,
                    },
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else {
        for (u, s) in &states {
            outln!("{:>5} {:<40} {s}", u.index, u.name)?;
        }
        let partial = std::fs::read_dir(dir.join(grid::UNITS_DIR))
            .map(|r| {
                r.flatten()
                    .filter(|e| e.file_name().to_string_lossy().starts_with(".partial-"))
                    .count()
            })
            .unwrap_or(0);
        if partial > 0 {
            outln!(
                "{partial} partial unit directories in {} (attempts running, or killed: a unit's \
                 next attempt on the same host removes those of dead processes)",
                dir.join(grid::UNITS_DIR).display()
            )?;
        }
        outln!(
            "{} of {} units complete; pending: {}",
            states.len() - left.len(),
            states.len(),
            if left.is_empty() {
                "none".to_string()
            } else {
                grid::array_spec(&left)
            }
        )?;
    }
    Ok(())
}

/// `uwhunt paper`: plan, run every unit not complete on `--jobs` threads, report.
pub(super) fn cmd_all(args: &GridArgs, dir: &Path, jobs: Option<usize>, json: bool) -> Result<()> {
    let planned = args.plan()?;
    let threads = threads(jobs, planned.plan.units.len());
    let notes = write_plan(dir, &planned)?;
    describe(&planned, Some(threads));
    for note in notes {
        eprintln!("{note}");
    }
    // From here on, as `paper run` and `paper report`: the grid of the plan read back.
    let g = Grid::read(dir)?;
    run_pending(&g, dir, |_| threads, json, "paper")
}

/// Runs every unit of `g` not complete in `dir` on `threads(pending units)` threads, then writes and prints the
/// report (`paper` and `sweep` alike; `what` names the command in the notes).
pub(super) fn run_pending(
    g: &Grid,
    dir: &Path,
    threads: impl FnOnce(usize) -> usize,
    json: bool,
    what: &str,
) -> Result<()> {
    let todo: Vec<PlanUnit> = pending(dir, g).into_iter().map(|(u, _)| u).collect();
    let threads = threads(todo.len());
    if todo.len() < g.plan.units.len() {
        eprintln!(
            "{what}: {} of {} units already complete in {}; running the other {}",
            g.plan.units.len() - todo.len(),
            g.plan.units.len(),
            dir.display(),
            todo.len()
        );
    }
    let wall = std::time::Instant::now();
    let total: u64 = todo.iter().map(|u| g.unit_episodes(u)).sum();
    let bar = episode_bar(total);
    bar.set_message(format!("{} units on {threads} threads", todo.len()));
    run_units(dir, g, &todo, threads, &bar)?;
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    let r = report(dir, g)?;
    print_report(&r, json, Some((wall_s, threads)))
}

/// Prints a written report: its markdown (or its JSON) and where it went.
pub(super) fn print_report(r: &Report, json: bool, wall: Option<(f64, usize)>) -> Result<()> {
    if r.rrd.is_none() && !cfg!(feature = "rerun") {
        if r.sweep {
            eprintln!(
                "note: built without the `rerun` feature, so no sweep.rrd; `uwhunt sweep report \
                 --out {}` from a build with it writes one",
                r.dir.display()
            );
        } else {
            eprintln!(
                "note: built without the `rerun` feature, so no paper.rrd; `uwhunt export {}` \
                 from a build with it writes one",
                r.dir.display()
            );
        }
    }
    if json {
        outln!("{}", r.json)?;
        return Ok(());
    }
    out!("{}", r.md)?;
    outln!(
        "\n{} trainings ({} cells x {} seeds), {} episodes each{}; wrote {}{}",
        r.runs,
        r.cells,
        r.seeds,
        r.episodes,
        wall.map_or(String::new(), |(s, t)| format!(
            ", in {s:.1} s wall on {t} threads"
        )),
        r.dir.join("report.md").display(),
        r.rrd
            .as_ref()
            .map_or(String::new(), |p| format!(" and {}", p.display()))
    )?;
    Ok(())
}
