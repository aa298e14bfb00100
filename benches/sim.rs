//! The lockstep executor's speed: the first simulated second of the follow-me scenario (1000
//! ticks of the world and every node of the graph, recording at 100 Hz). The real-time factor
//! is 1 s divided by the time per iteration.

use criterion::{criterion_group, criterion_main, Criterion};
use moca::config::MocaConfig;
use moca::exec::lockstep::{run, LockstepOptions};
use moca::exec::Run;
use moca_hal::sim::world::Scenario;

fn benches(c: &mut Criterion) {
    let text = include_str!("../config/scenarios/follow_me.toml");
    let opts = LockstepOptions {
        run: Run {
            scenario: Scenario::parse(text).expect("scenario"),
            map: None,
            config: MocaConfig::builtin().expect("config"),
            seed: 1,
            duration_s: 1.0,
        },
        record_every: 10,
        trace_every: 0,
        faults: Vec::new(),
        progress: false,
    };
    let mut group = c.benchmark_group("lockstep");
    group.sample_size(20);
    group.bench_function("1 s of follow_me (1000 ticks, recording at 100 Hz)", |b| {
        b.iter(|| {
            let mut sink = Vec::with_capacity(1 << 20);
            run(&opts, Some(&mut sink)).expect("run")
        })
    });
    group.finish();
}

criterion_group!(sim_benches, benches);
criterion_main!(sim_benches);
