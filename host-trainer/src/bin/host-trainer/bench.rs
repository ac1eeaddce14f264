//! `host-trainer bench` and `peak`: throughput against the machine's measured FMA peak.

use anyhow::{anyhow, Context, Result};
use host_trainer::config::{Algo, TrainConfig};
use std::path::PathBuf;

use crate::failure::{input, Failure};
use crate::train::{new_run_base, resolve, Overrides};

/// `bench --algo mambpo`: every shortcut combination, the reference (all off) first (or the
/// default path alone).
pub(crate) fn bench_mambpo(
    cfg: &TrainConfig,
    (env_steps, train_steps, default_path_only): (usize, u32, bool),
    repeats: usize,
    json: Option<PathBuf>,
) -> Result<(), Failure> {
    if env_steps == 0 || train_steps == 0 || repeats == 0 {
        return Err(input(anyhow!(
            "--mambpo-env-steps, --mambpo-train-steps and --repeats must be positive"
        )));
    }
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    println!(
        "bench mambpo: {} G={} M={} E={} threads={} ({} env steps x {} repeats per combination, {} model steps; floor at {} cores x {} GFLOP/s)",
        cfg.scenario.as_str(), cfg.grad_steps, cfg.model_rollouts_per_grad_step * cfg.grad_steps as usize,
        cfg.model_ensemble, cfg.threads, env_steps, repeats, train_steps, cores, host_trainer::lab::bench::CORE_PEAK_GFLOPS
    );
    // (chosen member only, drawn rows only, critic rows only); the third needs the second.
    let all = [
        (false, false, false),
        (true, false, false),
        (false, true, false),
        (true, true, false),
        (true, true, true),
    ];
    let combos: &[(bool, bool, bool)] = if default_path_only { &all[4..] } else { &all };
    let results = host_trainer::lab::mambpo_bench::bench_mambpo(
        cfg,
        combos,
        env_steps,
        repeats,
        train_steps,
        cores,
    )
    .map_err(|e| Failure {
        status: 1,
        error: anyhow!("bench: {e}"),
    })?;
    for r in &results {
        // The reference (all shortcuts off) is measured first unless only the default ran.
        let vs_reference = if default_path_only {
            String::new()
        } else {
            format!(
                "; speed-up vs reference {:.2}x",
                results[0].ms_per_env_step / r.ms_per_env_step
            )
        };
        let measured: String = r
            .measured_floors
            .iter()
            .map(|f| {
                format!(
                    "; {}-bit FMA peak measured {:.1} GFLOP/s on {} thread(s): {:.2}x its floor",
                    f.bits, f.peak_gflops, f.threads, f.ratio_to_floor
                )
            })
            .collect();
        println!(
            "chosen-member-only {} drawn-rows-only {} critic-rows-only {}: {:.1} ms/env step = gradient steps {:.1} + rollouts {:.1} ({:.0} rows) + model training {:.1}; GFLOP {:.2}+{:.2}+{:.2}; {:.1} GFLOP/s; floor {:.1} ms ({:.2}x){measured}{vs_reference}; CPU {:.1} ms/env step ({:.2} cores obtained)",
            r.chosen_member_only, r.drawn_rows_only, r.critic_rows_only, r.ms_per_env_step, r.ms_gradient_steps, r.ms_rollouts, r.rows_generated,
            r.ms_model_training, r.gflop_gradient_steps, r.gflop_rollouts, r.gflop_model_training, r.achieved_gflops,
            r.floor_ms_per_env_step, r.ratio_to_floor, r.cpu_ms_per_env_step, r.cores_used
        );
    }
    if let Some(path) = json {
        write_bench_json(
            &path,
            serde_json::json!({ "cores": cores, "config": cfg, "results": results }),
        )?;
    }
    Ok(())
}

pub(crate) fn bench(
    episodes: u64,
    mambpo: (usize, u32, bool),
    repeats: usize,
    threads_list: Option<&[usize]>,
    json: Option<PathBuf>,
    config: Option<PathBuf>,
    o: &Overrides,
) -> Result<(), Failure> {
    let base = new_run_base(config.as_deref(), o).map_err(input)?;
    let cfg = resolve(base, o).map_err(input)?;
    if cfg.algo == Algo::Mambpo {
        if threads_list.is_some() {
            return Err(input(anyhow!(
                "--threads-list applies to the MASAC bench; a MAMBPO bench measures one thread \
                 count: pass --threads N (one run per thread count)"
            )));
        }
        return bench_mambpo(&cfg, mambpo, repeats, json);
    }
    let threads_list = threads_list.unwrap_or(&[1, 2]);
    if threads_list.is_empty() || threads_list.contains(&0) || repeats == 0 || episodes == 0 {
        return Err(input(anyhow!(
            "--threads-list, --repeats and --measure-episodes must be positive"
        )));
    }
    println!(
        "bench: {} G={} batch={} ({} episodes x {} repeats per thread count)",
        cfg.scenario.as_str(),
        cfg.grad_steps,
        cfg.batch_size,
        episodes,
        repeats
    );
    println!(
        "load average before: {}",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    let mut results = Vec::new();
    for &threads in threads_list {
        let r = host_trainer::lab::bench::bench(&cfg, threads, episodes, repeats).map_err(|e| {
            Failure {
                status: 1,
                error: anyhow!("bench: {e}"),
            }
        })?;
        println!(
            "threads {}: {:.2} ms/env step (repeats {:?}) = sampling {:.2} + critic {:.2} + actor {:.2} + alpha {:.2} + env/other {:.2}; {:.3} GFLOP/grad step, {:.1} GFLOP/s achieved; floor {:.2} ms ({:.2}x)",
            r.threads, r.ms_per_env_step, r.repeats_ms, r.ms_sampling, r.ms_critic, r.ms_actor, r.ms_alpha,
            r.ms_other, r.gflop_per_grad_step, r.achieved_gflops, r.floor_ms_per_env_step,
            r.ms_per_env_step / r.floor_ms_per_env_step
        );
        for p in &r.measured_peaks {
            println!(
                "  {}-bit FMA peak measured {:.1} GFLOP/s on {} thread(s): the learning phases ran at {:.0} % of it",
                p.bits, p.peak_gflops, p.threads, 100.0 * p.fraction_achieved
            );
        }
        println!(
            "  CPU time {:.2} ms/env step over {:.2} cores actually obtained",
            r.cpu_ms_per_env_step, r.cores_used
        );
        results.push(r);
    }
    if results.len() > 1 {
        for r in &results[1..] {
            println!(
                "speed-up of {} threads over {} thread(s), same run: {:.2}x",
                r.threads,
                results[0].threads,
                results[0].ms_per_env_step / r.ms_per_env_step
            );
        }
    }
    if let Some(path) = json {
        write_bench_json(
            &path,
            serde_json::json!({ "config": cfg, "results": results }),
        )?;
    }
    Ok(())
}

pub(crate) fn peak(
    iters: u64,
    threads_list: &[usize],
    json: Option<PathBuf>,
) -> Result<(), Failure> {
    if iters == 0 || threads_list.is_empty() || threads_list.contains(&0) {
        return Err(input(anyhow!(
            "--iters and --threads-list must be positive"
        )));
    }
    let widths = host_trainer::kernels::peak::available_widths();
    if widths.is_empty() {
        return Err(input(anyhow!(
            "this CPU has neither AVX2+FMA nor AVX-512F; no FMA loop to measure"
        )));
    }
    let mut rates = Vec::new();
    for &bits in &widths {
        for &threads in threads_list {
            let r = host_trainer::kernels::peak::measure(bits, threads, iters)
                .expect("width was detected and threads > 0");
            println!(
                "{bits}-bit FMA, {threads} thread(s): {:.1} GFLOP/s ({:.1} per thread)",
                r.gflops,
                r.gflops / threads as f64
            );
            rates.push(r);
        }
    }
    if let Some(path) = json {
        write_bench_json(&path, serde_json::json!({ "peak": rates, "iters": iters }))?;
    }
    Ok(())
}

/// Writes a bench result file: `fields` (config and results) plus where it came from (command,
/// commit, machine, the load at the end: the machine may be shared) and the FLOP peak used.
pub(crate) fn write_bench_json(
    path: &std::path::Path,
    fields: serde_json::Value,
) -> Result<(), Failure> {
    let provenance = firmware_sim::provenance::Provenance::capture();
    let mut doc = serde_json::json!({
        "command": provenance.command,
        "commit": provenance.commit,
        "build_commit": provenance.build_commit,
        "dirty_tree": provenance.dirty_tree,
        "machine": provenance.machine,
        "loadavg_at_end": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "note": "other processes share this machine; compare thread counts only within this file",
        "core_peak_gflops": host_trainer::lab::bench::CORE_PEAK_GFLOPS,
        "flush_subnormals": host_trainer::kernels::fpenv::flushes_subnormals(),
        "heap_keeps_freed_memory": host_trainer::kernels::heap::keeps_freed_memory(),
    });
    if let (Some(doc), serde_json::Value::Object(fields)) = (doc.as_object_mut(), fields) {
        doc.extend(fields);
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(input)?;
    }
    let text = serde_json::to_string_pretty(&doc).map_err(|e| input(e.into()))?;
    host_trainer::run::checkpoint::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
        .map_err(input)?;
    println!("wrote {}", path.display());
    Ok(())
}
