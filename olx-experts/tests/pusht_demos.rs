//! Demo generation is deterministic per seed whatever the thread count.

use olx_experts::demos::generate;
use olx_experts::pusht::MarkovianPushExpert;
use olx_tasks::pusht::{PushT, PushTConfig, Variant};

fn batch(threads: usize) -> olx_experts::demos::DemoBatch {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let seeds: Vec<u64> = (20..26).collect();
    pool.install(|| {
        generate(
            &seeds,
            || PushT::new(Variant::M),
            || MarkovianPushExpert::new(PushTConfig::m()),
        )
        .unwrap()
    })
}

#[test]
fn demos_do_not_depend_on_the_thread_count() {
    let one = batch(1);
    let two = batch(2);
    assert_eq!(one.attempts.len(), 6);
    assert_eq!(
        one.attempts.iter().map(|o| o.seed).collect::<Vec<_>>(),
        (20..26).collect::<Vec<_>>()
    );
    assert!(!one.episodes.is_empty());
    assert!(one.episodes.iter().all(|e| e.outcome.success));
    assert_eq!(one, two);
}
