//! `device::pin_cpu_matmul_threads` fixes `RAYON_NUM_THREADS` at candle's own default, and
//! keeps a value the user set. (One test in its own binary: it writes the environment.)

use olx_policy::device::pin_cpu_matmul_threads;

#[test]
fn pins_candles_default_once_and_keeps_a_users_value() {
    std::env::remove_var("RAYON_NUM_THREADS");
    let found = candle_core::utils::get_num_threads();
    assert_eq!(pin_cpu_matmul_threads(), found);
    assert_eq!(
        std::env::var("RAYON_NUM_THREADS").unwrap(),
        found.to_string()
    );
    // candle now reads the pinned value instead of counting cores.
    assert_eq!(candle_core::utils::get_num_threads(), found);
    std::env::set_var("RAYON_NUM_THREADS", "3");
    assert_eq!(pin_cpu_matmul_threads(), 3);
    assert_eq!(candle_core::utils::get_num_threads(), 3);
    // An unusable value is replaced by candle's default.
    std::env::set_var("RAYON_NUM_THREADS", "zero");
    let n = pin_cpu_matmul_threads();
    assert!(n >= 1);
    assert_eq!(std::env::var("RAYON_NUM_THREADS").unwrap(), n.to_string());
}
