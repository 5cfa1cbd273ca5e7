//! Sensor models: ideal readings equal the truth; quantization, offset and
//! seeded Gaussian noise behave as configured and deterministically.

use firmware_model::plant::{
    Inputs, Plant, PositionSensorConfig, PressureSensorConfig, SensorConfig,
};
use firmware_model::rig_file::RigFile;

fn plant(sensors: SensorConfig) -> Plant {
    let mut file = RigFile::FIG11;
    file.sensors = sensors;
    Plant::try_from(&file).unwrap()
}

#[test]
fn ideal_sensors_read_the_truth() {
    let mut p = plant(SensorConfig::IDEAL);
    for k in 0..50 {
        let out = p.step(1.0e-4, &Inputs::current(if k < 25 { 0.01 } else { -0.005 }));
        let m = out.measured;
        assert_eq!(m.spool_m, out.spool_m);
        assert_eq!(m.piston_position_m, out.piston_position_m);
        assert_eq!(m.supply_pressure_pa, out.supply_pressure_pa);
        assert_eq!(m.pressure_a_pa, out.pressure_a_pa);
        assert_eq!(m.pressure_b_pa, out.pressure_b_pa);
    }
}

#[test]
fn default_readings_are_quantized_and_close() {
    let config = SensorConfig::DEFAULT;
    let mut p = plant(config);
    for _ in 0..200 {
        let out = p.step(1.0e-4, &Inputs::current(0.004));
        let m = out.measured;
        let on_grid = |x: f64, r: f64| ((x / r) - (x / r).round()).abs() < 1e-6;
        assert!(on_grid(m.spool_m, config.spool.resolution_m));
        assert!(on_grid(m.piston_position_m, config.piston.resolution_m));
        assert!(on_grid(m.pressure_a_pa, config.pressure_a.resolution_pa));
        // Within quantization plus 6 sigma.
        let close = |x: f64, t: f64, r: f64, s: f64| (x - t).abs() <= r + 6.0 * s;
        assert!(close(m.spool_m, out.spool_m, 1e-7, 1e-7));
        assert!(close(
            m.piston_position_m,
            out.piston_position_m,
            1e-6,
            0.5e-6
        ));
        assert!(close(
            m.supply_pressure_pa,
            out.supply_pressure_pa,
            1e3,
            2e3
        ));
        assert!(close(m.pressure_b_pa, out.pressure_b_pa, 1e3, 2e3));
    }
}

#[test]
fn offset_and_noise_statistics() {
    let config = SensorConfig {
        seed: 42,
        spool: PositionSensorConfig {
            resolution_m: 0.0,
            noise_std_m: 2.0e-6,
            offset_m: 5.0e-6,
        },
        supply_pressure: PressureSensorConfig {
            resolution_pa: 0.0,
            noise_std_pa: 0.0,
            offset_pa: -1.0e4,
        },
        ..SensorConfig::IDEAL
    };
    let mut p = plant(config);
    let n = 20_000;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..n {
        // Disabled: the spool stays at exactly 0.
        let out = p.step(1.0e-5, &Inputs::DISABLED);
        let e = out.measured.spool_m - out.spool_m;
        sum += e;
        sum2 += e * e;
        assert_eq!(
            out.measured.supply_pressure_pa,
            out.supply_pressure_pa - 1.0e4
        );
        assert_eq!(out.measured.piston_position_m, out.piston_position_m);
    }
    let mean = sum / n as f64;
    let std = (sum2 / n as f64 - mean * mean).sqrt();
    assert!((mean - 5.0e-6).abs() < 0.05e-6, "{mean}");
    assert!((std / 2.0e-6 - 1.0).abs() < 0.03, "{std}");
}

#[test]
fn same_seed_same_readings_other_seed_other_readings() {
    let run = |seed: u64| {
        let mut p = plant(SensorConfig {
            seed,
            ..SensorConfig::DEFAULT
        });
        (0..100)
            .map(|_| p.step(1.0e-4, &Inputs::current(0.007)).measured)
            .collect::<Vec<_>>()
    };
    let a = run(7);
    assert_eq!(a, run(7));
    assert_ne!(a, run(8));
}
