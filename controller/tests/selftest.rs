//! The self-test closes the loop in both float types, and its digest is reproducible.

use controller::selftest::{paper_config, run_paper, PAPER_TICKS};
use controller::{ControllerKind, NoClock, PaperController};

#[test]
fn selftest_closes_the_loop_in_f64_and_f32() {
    let mut d64 = None;
    for _ in 0..2 {
        let mut c = Box::new(PaperController::<f64>::new(paper_config(ControllerKind::Mbd)).unwrap());
        let d = run_paper(&mut c, PAPER_TICKS, &mut NoClock, |_, _, _| {});
        eprintln!("f64: {d:?}");
        assert_eq!(d.ticks, 4000);
        assert_eq!(d.waypoints_reached, 4);
        assert_eq!(d.violations, 0);
        assert_eq!(d.fallbacks, 0);
        assert!(d.cross_track_final < 0.01);
        if let Some(prev) = d64 {
            assert_eq!(prev, d, "the same run twice gives the same digest");
        }
        d64 = Some(d);
    }
    let mut c = Box::new(PaperController::<f32>::new(paper_config(ControllerKind::Mbd)).unwrap());
    let d = run_paper(&mut c, PAPER_TICKS, &mut NoClock, |_, _, _| {});
    eprintln!("f32: {d:?}");
    assert_eq!(d.waypoints_reached, 4);
    assert_eq!(d.violations, 0);
    assert!(d.cross_track_final < 0.01);
    let d64 = d64.unwrap();
    assert!((d.speed_dip_max - d64.speed_dip_max).abs() <= 0.05 * d64.speed_dip_max);
    assert_ne!(
        d.checksum, d64.checksum,
        "f32 and f64 commands differ in their bits"
    );
}
