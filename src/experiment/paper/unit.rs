//! Running units: one training cell or one condition's reference teams, into the unit's
//! staging directory; the pending units of a grid on threads.

use super::*;
use crate::record::train::CheckpointBody;

/// What one unit computed: `result.msgpack` (msgpack, named fields; floats as their bits).
#[derive(Debug, Serialize, Deserialize)]
pub(super) enum UnitOutput {
    Run {
        result: Box<UnitResult>,
        curve: Box<Curve>,
    },
    Reference(Box<ReferenceResult>),
}

/// What running a unit did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ran {
    Ran,
    AlreadyComplete,
}

/// Runs one unit into its directory, unless it is complete.
pub fn run_one(
    dir: &Path,
    g: &Grid,
    unit: &PlanUnit,
    bar: &dyn Progress,
) -> Result<Ran, PaperError> {
    let what = format!("unit {} ({})", unit.index, unit.name);
    match grid::unit_state(dir, unit) {
        UnitState::Complete(_) => {
            bar.inc(g.unit_episodes(unit));
            return Ok(Ran::AlreadyComplete);
        }
        UnitState::Missing => {}
        UnitState::Bad { file, why } => {
            bar.note(&format!("{what}: {file}: {why}; running it again"));
        }
    }
    // A signal has asked to stop: no unit starts.
    crate::record::stop::check().with_step(|| what.clone())?;
    let (staging, left) = Staging::begin(dir, unit).with_step(|| what.clone())?;
    if left.removed > 0 {
        bar.note(&format!(
            "{what}: removed what {} interrupted attempt(s) left behind",
            left.removed
        ));
    }
    if left.others > 0 {
        bar.note(&format!(
            "{what}: {} other attempt(s) may be running it (partial directories of another \
             host or a live process); whichever finishes first is kept",
            left.others
        ));
    }
    let cell = g.cell(unit);
    let out = match unit.kind {
        UnitKind::Run => {
            let resume = grid::resume_dir(dir, unit);
            let (result, curve) = run_unit(
                cell,
                unit,
                (staging.path(), &resume),
                g.plan.eval_episodes,
                bar,
            )?;
            // The checkpoints go into the unit, where a training's checkpoints are
            // (`<name>.ckpt/`, for `replay --checkpoints`); a failure leaves them behind.
            let kept = staging.path().join(format!("{}.ckpt", unit.name));
            if resume.is_dir() && std::fs::rename(&resume, &kept).is_err() {
                bar.note(&format!(
                    "{what}: its checkpoints stay in {}",
                    resume.display()
                ));
            }
            UnitOutput::Run {
                result: Box::new(result),
                curve: Box::new(curve),
            }
        }
        UnitKind::Reference => UnitOutput::Reference(Box::new(
            run_reference(cell, unit.seed, g.plan.eval_episodes)
                .with_step(|| format!("the reference teams of {what}"))?,
        )),
    };
    let bytes =
        rmp_serde::to_vec_named(&out).with_step(|| "cannot encode a unit's result".to_string())?;
    match staging
        .commit(dir, unit, &bytes)
        .with_step(|| format!("cannot commit {what}"))?
    {
        grid::Committed::Written(_) => Ok(Ran::Ran),
        grid::Committed::AlreadyComplete(_) => Ok(Ran::AlreadyComplete),
    }
}

/// The units not complete.
pub fn pending(dir: &Path, g: &Grid) -> Vec<(PlanUnit, UnitState)> {
    g.plan
        .units
        .iter()
        .map(|u| (u.clone(), grid::unit_state(dir, u)))
        .filter(|(_, s)| !matches!(s, UnitState::Complete(_)))
        .collect()
}

/// Runs `units` on `threads` threads; the first error (in unit order) is returned.
pub fn run_units(
    dir: &Path,
    g: &Grid,
    units: &[PlanUnit],
    threads: usize,
    bar: &dyn Progress,
) -> Result<usize, PaperError> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Ran, PaperError>>>> =
        Mutex::new((0..units.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(unit) = units.get(i) else { break };
                    let r = run_one(dir, g, unit, bar);
                    results.lock().expect("no thread panics holding the lock")[i] = Some(r);
                }
            });
        }
    });
    let mut ran = 0;
    for r in results.into_inner().expect("the workers are done") {
        if r.expect("every unit ran")? == Ran::Ran {
            ran += 1;
        }
    }
    Ok(ran)
}

/// Runs every episode of `cfg` with the given hunters (and model) and returns the ends.
pub(super) fn run_team(cfg: &Config, model: Option<Model>) -> Result<Vec<EpisodeEnd>, PaperError> {
    let sim = crate::policies::World::new(cfg, model.map(std::sync::Arc::new))?;
    Ok(crate::experiment::eval::run_episodes(&sim, 1))
}

/// `cfg`'s evaluation config: the evaluation seed, `episodes` episodes, these hunters.
pub(super) fn eval_config(cfg: &Config, episodes: u32, hunters: HunterPolicyKind) -> Config {
    let mut c = cfg.clone();
    c.run.seed = cfg.run.seed.wrapping_add(EVAL_SEED_OFFSET);
    c.run.episodes = episodes;
    c.policy.hunters = hunters;
    c
}

/// Where a unit's training starts: from the latest checkpoint an earlier attempt left in
/// `resume` (a signal stopped it: see [`grid::resume_dir`]) when it is of this config, with
/// the episodes it holds; else from scratch. A checkpoint that cannot be used is noted and
/// passed over (the training starts again: the same bytes, later).
fn resume_point(
    cfg: &Config,
    resume: &Path,
    name: &str,
    bar: &dyn Progress,
) -> (Start, Vec<crate::msg::TrainEpisode>) {
    let fresh = || {
        let start = Start::Fresh {
            cfg: cfg.clone(),
            record_all_slots: false,
        };
        (start, Vec::new())
    };
    let Ok(Some(path)) = crate::record::train_replay::checkpoint_at_or_before(resume, u32::MAX)
    else {
        return fresh();
    };
    let body = std::fs::read(&path)
        .map_err(|e| e.to_string())
        .and_then(|b| CheckpointBody::from_bytes(&b, &path).map_err(|e| e.to_string()));
    let same = |b: &CheckpointBody| {
        b.config()
            .is_ok_and(|c| c.to_canonical_toml() == cfg.to_canonical_toml())
    };
    match body.and_then(|b| match b.train_episodes() {
        Ok(eps) if same(&b) => Ok((b, eps)),
        Ok(_) => Err("it is of another config".into()),
        Err(e) => Err(e.to_string()),
    }) {
        Ok((b, eps)) => {
            bar.note(&format!(
                "{name}: going on from {} (an earlier attempt was stopped)",
                path.display()
            ));
            (Start::Resume(Box::new(b)), eps)
        }
        Err(why) => {
            bar.note(&format!(
                "{name}: cannot go on from {} ({why}); training from the start",
                path.display()
            ));
            fresh()
        }
    }
}

/// Trains one cell with one seed into `dir` (its model file and training recording; its
/// checkpoints in `resume`, going on from the latest there), runs its never-learning twin and
/// evaluates both networks.
pub(super) fn run_unit(
    cell: &Cell,
    unit: &PlanUnit,
    (dir, resume): (&Path, &Path),
    eval_n: u32,
    bar: &dyn Progress,
) -> Result<(UnitResult, Curve), PaperError> {
    let seed = unit.seed;
    let mut cfg = cell.cfg.clone();
    cfg.run.seed = seed;
    let mut paths = TrainPaths::beside(&dir.join(format!("{}.uwm", unit.name)));
    paths.checkpoints = resume.to_path_buf();
    let (start, mut episodes) = resume_point(&cfg, resume, &unit.name, bar);
    let (_, model) = train_to_files(start, &paths, |m| {
        episodes.push(m.clone());
        bar.inc(1);
    })
    .with_step(|| format!("cannot train {} with seed {seed}", cell.name))?;
    // The twin that never learns: the same run, no gradient step.
    let mut nl_cfg = cfg.clone();
    nl_cfg.dqn.steps_per_slot = 0;
    let mut t = Trainer::new(&nl_cfg);
    let mut nl = Vec::with_capacity(cfg.dqn.episodes as usize);
    while !t.finished() {
        crate::record::stop::check().with_step(|| format!("the twin of {}", unit.name))?;
        nl.push(
            t.train_episode(&mut NullSink, false)
                .expect("NullSink never fails"),
        );
        bar.inc(1);
    }
    let window = cfg.dqn.kappa_window as usize;
    let c = paper::curve(&episodes, window);
    let hash = model.hash();
    // With a learning target, the untrained hunters and the pursuit team face the run's
    // trained target, as the trained hunters do.
    let untrained = Model::from_training_with_target(
        &cfg,
        &initial_network(&cfg),
        model.target_net.as_ref(),
        0,
    );
    let pursuit_vs_target = if cfg.policy.target == TargetPolicyKind::Dqn {
        Some(paper::OutcomeStats::of(&run_team(
            &eval_config(&cfg, eval_n, HunterPolicyKind::Pursuit),
            Some(model.clone()),
        )?))
    } else {
        None
    };
    let eval = paper::OutcomeStats::of(&run_team(
        &eval_config(&cfg, eval_n, HunterPolicyKind::Dqn),
        Some(model),
    )?);
    let u = paper::OutcomeStats::of(&run_team(
        &eval_config(&cfg, eval_n, HunterPolicyKind::Dqn),
        Some(untrained),
    )?);
    Ok((
        UnitResult {
            cell: cell.name.clone(),
            delay: cell.delay.clone(),
            tau_max_n: cell.tau_max_n,
            variant: cell.variant.clone(),
            seed,
            model_hash: hash,
            training: c.summary.clone(),
            no_learning: paper::summarize_curve(&nl, window),
            eval,
            untrained: u,
            pursuit_vs_target,
        },
        c,
    ))
}

/// The reference teams of one condition and seed: pursuit (whose episodes also measure the
/// conditions, against the same episodes without disturbance) and random turns. With a
/// learning target these face the scripted `flee` target (a condition's references are shared
/// by its runs, each of which trained its own target); each run's row has the pursuit team
/// against its trained target.
pub(super) fn run_reference(
    cell: &Cell,
    seed: u64,
    eval_n: u32,
) -> Result<ReferenceResult, PaperError> {
    let mut cfg = cell.cfg.clone();
    cfg.run.seed = seed;
    if cfg.policy.target == TargetPolicyKind::Dqn {
        cfg.policy.target = TargetPolicyKind::Flee;
    }
    let pursuit = eval_config(&cfg, eval_n, HunterPolicyKind::Pursuit);
    let measure = |c: &Config| -> Result<ConditionsSink, PaperError> {
        let sim = crate::policies::World::new(c, None)?;
        let mut sink = ConditionsSink::new(c.scenario.num_uuvs as usize, c.time.slot_s);
        match sim.run(&mut sink, |_| {}) {
            Ok(_) => Ok(sink),
            Err(never) => match never {},
        }
    };
    let with = measure(&pursuit)?;
    let calm = if cell.tau_max_n > 0.0 {
        let mut c = pursuit.clone();
        c.disturbance.tau_max_n = 0.0;
        Some(measure(&c)?)
    } else {
        None
    };
    let random = run_team(&eval_config(&cfg, eval_n, HunterPolicyKind::Random), None)?;
    Ok(ReferenceResult {
        delay: cell.delay.clone(),
        tau_max_n: cell.tau_max_n,
        seed,
        pursuit: paper::OutcomeStats::of(&with.ends),
        random: paper::OutcomeStats::of(&random),
        conditions: with.finish(calm.as_ref()),
    })
}
