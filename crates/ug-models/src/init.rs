//! Reproducible network initialisation.

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor};

/// Serialises seeded initialisation: the device's generator is shared by every thread, so two
/// networks initialised at once would interleave their draws.
static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Touches every parameter, so that burn's lazy initialisation draws now.
struct Materialise;

impl ModuleVisitor for Materialise {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// The module `build` makes, with every parameter drawn from the device generator seeded with
/// `seed`: the same seed gives the same weights whatever else runs at the time.
pub fn seeded<M: Module>(device: &Device, seed: u64, build: impl FnOnce() -> M) -> M {
    let _guard = INIT.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    device.seed(seed);
    let m = build();
    m.visit(&mut Materialise);
    m
}
