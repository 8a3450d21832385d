//! Data-parallel training over several devices, as Burn's own multi-device strategy does it
//! (burn-train's `MultiDevice` with the optimiser on the main device): the batch is split into
//! one shard per device, each device runs forward and backward on a `fork` of the model (same
//! parameter ids, its own autodiff graph) in its own thread, the gradients are moved to the
//! main device (`devices[0]`) and summed, and one optimiser step runs there.
//!
//! Each shard's loss is weighted by `n_k / N` before the backward pass, so the summed
//! gradient is the gradient of the batch-weighted mean loss (burn-train sums unweighted,
//! i.e. takes K times the batch per step).
//!
//! What runs here: two CPU "devices" (flex has one CPU device, so both shards use it; the
//! threads, forks, gradient moves and sums are all exercised). Several GPUs (`--device cuda
//! --devices 0,1`) take the same path with real transfers; no GPU was available to run it.

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;

/// Runs `f` on each shard, shard `k` on `devices[k]`, and returns the gradients summed on
/// `devices[0]` with what `f` returned per shard, in shard order.
///
/// `f(replica, shard, device)` must build its inputs on `device` and return the (already
/// weighted) scalar loss of its shard and anything to report.
///
/// # Panics
/// When there are more shards than devices, or a worker thread panics.
pub fn sharded_gradients<M, S, T, F>(
    model: &M,
    devices: &[Device],
    shards: Vec<S>,
    f: F,
) -> (GradientsParams, Vec<T>)
where
    M: Module,
    S: Send,
    T: Send,
    F: Fn(M, S, &Device) -> (Tensor<1>, T) + Sync,
{
    assert!(
        shards.len() <= devices.len(),
        "{} shards for {} devices",
        shards.len(),
        devices.len()
    );
    let main = &devices[0];
    let results: Vec<(GradientsParams, T)> = std::thread::scope(|scope| {
        let handles: Vec<_> = shards
            .into_iter()
            .zip(devices)
            .map(|(shard, device)| {
                let f = &f;
                let replica = model.clone().fork(device);
                scope.spawn(move || {
                    let (loss, extra) = f(replica.clone(), shard, device);
                    let grads = GradientsParams::from_grads(loss.backward(), &replica);
                    (grads, extra)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a data-parallel worker panicked"))
            .collect()
    });
    let mut acc = GradientsAccumulator::<M>::new();
    let mut extras = Vec::with_capacity(results.len());
    for (grads, extra) in results {
        acc.accumulate(model, grads.to_device(main, model));
        extras.push(extra);
    }
    (acc.grads(), extras)
}

/// Splits `n` items into at most `k` contiguous, nearly equal shards: `(start, end)` ranges.
pub fn shard_ranges(n: usize, k: usize) -> Vec<(usize, usize)> {
    let k = k.clamp(1, n.max(1));
    let base = n / k;
    let extra = n % k;
    let mut out = Vec::with_capacity(k);
    let mut start = 0;
    for i in 0..k {
        let len = base + usize::from(i < extra);
        if len > 0 {
            out.push((start, start + len));
        }
        start += len;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};

    #[test]
    fn shards_cover_the_batch_in_order() {
        assert_eq!(shard_ranges(5, 2), vec![(0, 3), (3, 5)]);
        assert_eq!(shard_ranges(1, 4), vec![(0, 1)]);
        assert_eq!(shard_ranges(4, 4), vec![(0, 1), (1, 2), (2, 3), (3, 4)]);
        assert_eq!(shard_ranges(0, 2), Vec::<(usize, usize)>::new());
    }

    /// The gradient of the mean loss over a batch of 4 on one device equals the sum of the
    /// n_k/N-weighted shard gradients over two (CPU) devices.
    #[test]
    fn two_devices_give_the_full_batch_gradient() {
        let device = Device::flex().autodiff();
        device.seed(7);
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let x: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
        let batch = |rows: std::ops::Range<usize>, dev: &Device| {
            let v = x[rows.start * 3..rows.end * 3].to_vec();
            Tensor::<2>::from_data(TensorData::new(v, [rows.len(), 3]), dev)
        };
        let loss = |m: &Linear, input: Tensor<2>| m.forward(input).powi_scalar(2).mean();

        let full =
            GradientsParams::from_grads(loss(&model, batch(0..4, &device)).backward(), &model);
        let devices = vec![device.clone(), device.clone()];
        let shards: Vec<(usize, usize)> = shard_ranges(4, 2);
        let (grads, sizes) = sharded_gradients(&model, &devices, shards, |m, (a, b), dev| {
            let w = (b - a) as f64 / 4.0;
            (loss(&m, batch(a..b, dev)).reshape([1]) * w, b - a)
        });
        assert_eq!(sizes, vec![2, 2]);
        let id = model.weight.id;
        let g1 = full
            .get::<2>(id)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let g2 = grads
            .get::<2>(id)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (a, b) in g1.iter().zip(&g2) {
            assert!((a - b).abs() < 1e-6, "{g1:?} vs {g2:?}");
        }
        let b1 = full.get::<1>(model.bias.as_ref().unwrap().id).unwrap();
        let b2 = grads.get::<1>(model.bias.as_ref().unwrap().id).unwrap();
        let (b1, b2) = (
            b1.into_data().try_to_vec::<f32>().unwrap(),
            b2.into_data().try_to_vec::<f32>().unwrap(),
        );
        for (a, b) in b1.iter().zip(&b2) {
            assert!((a - b).abs() < 1e-6, "{b1:?} vs {b2:?}");
        }
    }
}
