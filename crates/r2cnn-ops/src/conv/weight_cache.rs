//! Winograd's transformed weights kept from one call to the next, for inference.
//!
//! A 3x3 convolution by Winograd multiplies in the transformed domain, so each forward pass
//! first turns every `[O, C, 3, 3]` weight into `[O, A², C]` (`G g Gᵀ`, `A² = 36` for
//! F(4x4, 3x3): 4x the weight). For the RPN's 1024-channel convolution that is 151 MB written
//! per call, 0.018 s of its 0.056 s (2 threads, Zen 3 EPYC, 2026-12-22); the transform
//! depends on the weight alone, which does not change from one inference to the next.
//!
//! [`keep_transformed_weights`] turns on a process-wide cache of the transformed weights,
//! bounded in bytes, least recently used out first. An entry is keyed by the address and
//! length of the weight's buffer and *holds that buffer* (a clone of the flex tensor): flex
//! copies a shared buffer before any write into it (`Arc::make_mut`), so a cached buffer
//! cannot change and cannot be freed and reused while its entry lives — a hit is always the
//! very weight it was computed from. A weight updated in place (an SGD step) is copied first
//! and looks up as a new weight.
//!
//! It is for inference: with weights that change every step, each step would add an entry
//! and force the update to copy the weight its entry holds. So it is off until an inference
//! entry point (`eval`, the inference bench, a program embedding a `Detector`) turns it on.

use std::sync::{Arc, Mutex};

use burn::backend::Flex;
use burn::backend::tensor::FloatTensor;

use super::winograd::Variant;
use crate::f32s;

type FlexTensor = FloatTensor<Flex>;

/// What [`keep_transformed_weights`] suggests for ResNet-50 C4 and the RPN at F(4x4, 3x3):
/// 256 MiB (they need 207 MB: the RPN 151 MB, layer3's five 9.4 MB each).
pub const DEFAULT_TRANSFORMED_WEIGHT_BYTES: usize = 256 << 20;

/// Keeps up to `bytes` of Winograd's transformed weights between calls (the weights they
/// come from stay alive while cached); `0` turns the cache off and empties it. Returns the
/// bytes held after the change.
pub fn keep_transformed_weights(bytes: usize) -> usize {
    let mut cache = CACHE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    cache.budget = bytes;
    cache.evict_to(bytes);
    cache.held
}

/// One cached weight.
struct Entry {
    /// The weight's buffer, held so that it stays what it was (see the module's comment).
    _weight: FlexTensor,
    address: usize,
    len: usize,
    variant: Variant,
    transformed: Arc<Vec<f32>>,
    last_used: u64,
}

impl Entry {
    fn bytes(&self) -> usize {
        self.transformed.len() * std::mem::size_of::<f32>()
    }
}

struct Cache {
    budget: usize,
    held: usize,
    clock: u64,
    entries: Vec<Entry>,
}

/// What identifies a cached transform: the weight buffer's address and length, the variant.
type Key = (usize, usize, Variant);

impl Cache {
    /// The transform under `key`, now the most recently used.
    fn get(&mut self, key: Key) -> Option<Arc<Vec<f32>>> {
        self.clock += 1;
        let now = self.clock;
        let entry = self
            .entries
            .iter_mut()
            .find(|e| (e.address, e.len, e.variant) == key)?;
        entry.last_used = now;
        Some(Arc::clone(&entry.transformed))
    }

    /// Caches `transformed` of `weight` under `key` when it fits the budget and is not there
    /// yet, dropping the least recently used entries to make room.
    fn insert(&mut self, weight: &FlexTensor, key: Key, transformed: &Arc<Vec<f32>>) {
        let bytes = transformed.len() * std::mem::size_of::<f32>();
        let known = self
            .entries
            .iter()
            .any(|e| (e.address, e.len, e.variant) == key);
        if bytes > self.budget || known {
            return;
        }
        self.evict_to(self.budget - bytes);
        self.held += bytes;
        self.clock += 1;
        let (address, len, variant) = key;
        self.entries.push(Entry {
            _weight: weight.clone(),
            address,
            len,
            variant,
            transformed: Arc::clone(transformed),
            last_used: self.clock,
        });
    }

    /// Drops the least recently used entries until at most `bytes` are held.
    fn evict_to(&mut self, bytes: usize) {
        while self.held > bytes {
            let Some(oldest) = (0..self.entries.len()).min_by_key(|&i| self.entries[i].last_used)
            else {
                break;
            };
            let entry = self.entries.swap_remove(oldest);
            self.held -= entry.bytes();
        }
    }
}

static CACHE: Mutex<Cache> = Mutex::new(Cache {
    budget: 0,
    held: 0,
    clock: 0,
    entries: Vec::new(),
});

/// The transformed weights of `weight` (contiguous f32, `[O, C, 3, 3]`) for `variant`, from
/// the cache or made by `transform` and cached; `None` while the cache is off or when they
/// could never fit it (the forward pass then transforms chunk by chunk, as without a cache).
pub(super) fn transformed(
    weight: &FlexTensor,
    variant: Variant,
    transform: impl FnOnce() -> Vec<f32>,
) -> Option<Arc<Vec<f32>>> {
    let key = key_of(weight, variant);
    let bytes = key.1 / 9 * variant.positions() * std::mem::size_of::<f32>();
    {
        let mut cache = lock();
        if cache.budget == 0 || bytes > cache.budget {
            return None;
        }
        if let Some(kept) = cache.get(key) {
            return Some(kept);
        }
    }
    // Outside the lock: other threads' convolutions may look up meanwhile.
    let transformed = Arc::new(transform());
    lock().insert(weight, key, &transformed);
    Some(transformed)
}

fn key_of(weight: &FlexTensor, variant: Variant) -> Key {
    let values = f32s(weight);
    (values.as_ptr() as usize, values.len(), variant)
}

fn lock() -> std::sync::MutexGuard<'static, Cache> {
    // A panic elsewhere while holding the lock leaves the cache consistent (every update is
    // complete before the guard drops), so a poisoned lock is used as it is.
    CACHE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Whether the cache holds `weight`'s transform for `variant` (for tests).
#[cfg(test)]
fn holds(weight: &FlexTensor, variant: Variant) -> bool {
    let key = key_of(weight, variant);
    lock()
        .entries
        .iter()
        .any(|e| (e.address, e.len, e.variant) == key)
}

#[cfg(test)]
mod tests {
    use burn::backend::ops::FloatTensorOps;
    use burn::tensor::TensorData;
    use burn::tensor::ops::ConvOptions;

    use super::*;
    use crate::conv::Then;
    use crate::conv::flex::forward;

    fn tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
        FlexTensor::from_data(TensorData::new(values, shape))
    }

    fn values(t: FlexTensor) -> Vec<f32> {
        f32s(&t).to_vec()
    }

    fn ramp(n: usize, s: usize) -> Vec<f32> {
        (0..n).map(|v| ((v * s) % 17) as f32 / 17.0 - 0.5).collect()
    }

    #[test]
    fn the_least_recently_used_go_first_and_the_budget_holds() {
        // A cache of its own (the global one is shared with every test of this process).
        let mut cache = Cache {
            budget: 3 * 400,
            held: 0,
            clock: 0,
            entries: Vec::new(),
        };
        let weights: Vec<FlexTensor> = (0..4).map(|i| tensor(ramp(9, i + 1), vec![9])).collect();
        let keys: Vec<Key> = weights.iter().map(|w| key_of(w, Variant::F4)).collect();
        let transform = Arc::new(vec![0.0f32; 100]); // 400 bytes
        for (w, &k) in weights.iter().zip(&keys).take(3) {
            cache.insert(w, k, &transform);
        }
        assert_eq!(cache.held, 1200);
        assert!(cache.get(keys[0]).is_some()); // 0 is now the most recently used
        cache.insert(&weights[3], keys[3], &transform); // evicts 1, the oldest
        assert_eq!(cache.held, 1200);
        let held: Vec<bool> = keys.iter().map(|&k| cache.get(k).is_some()).collect();
        assert_eq!(held, [true, false, true, true]);
        // Another variant of the same weight is another entry; one that does not fit is not
        // kept; a known key is not added twice.
        let f2 = key_of(&weights[0], Variant::F2);
        assert!(cache.get(f2).is_none());
        cache.insert(&weights[0], keys[0], &transform);
        assert_eq!(cache.entries.len(), 3);
        cache.insert(&weights[0], f2, &Arc::new(vec![0.0f32; 301]));
        assert!(cache.get(f2).is_none());
        assert_eq!(cache.held, 1200);
        cache.evict_to(0);
        assert_eq!((cache.held, cache.entries.len()), (0, 0));
    }

    #[test]
    fn cached_transforms_give_the_same_outputs_and_follow_weight_updates() {
        // Reference: the same forward pass with the cache off (each call transforms the
        // weight itself). The global cache is on for the rest of this test: other tests of
        // the process that run meanwhile get the same values either way.
        let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        let (c, o) = (24, 32);
        let x = tensor(ramp(c * 12 * 10, 3), vec![1, c, 12, 10]);
        let weight = tensor(ramp(o * c * 9, 5), vec![o, c, 3, 3]);
        let bias = tensor(ramp(o, 7), vec![o]);
        let run = |w: &FlexTensor| {
            values(forward(
                x.clone(),
                w.clone(),
                None,
                bias.clone(),
                &options,
                Then::Relu,
            ))
        };
        let uncached = run(&weight);
        keep_transformed_weights(1 << 30);
        let first = run(&weight);
        assert!(
            holds(&weight, Variant::F4),
            "the weight's transform is kept"
        );
        let again = run(&weight);
        assert_eq!(first, uncached);
        assert_eq!(again, uncached);
        // An update in place of a copy of the weight (as SGD's) copies the buffer the cache
        // holds first, so it looks up as a new weight and computes with the new values.
        let delta = tensor(ramp(o * c * 9, 11), vec![o, c, 3, 3]);
        let updated = crate::sgd::scale_add_flex(weight.clone(), 1.0, &delta, 0.5, None);
        assert_ne!(key_of(&updated, Variant::F4), key_of(&weight, Variant::F4));
        let with_update = run(&updated);
        // A budget the transform cannot fit: it is not made whole (the forward pass goes
        // chunk by chunk, as with the cache off).
        keep_transformed_weights(o * c * Variant::F4.positions() * 4 - 1);
        let other = tensor(ramp(o * c * 9, 13), vec![o, c, 3, 3]);
        let never = || -> Vec<f32> { panic!("a transform that cannot be kept is not made whole") };
        assert!(transformed(&other, Variant::F4, never).is_none());
        keep_transformed_weights(0);
        assert!(!holds(&weight, Variant::F4) && !holds(&updated, Variant::F4));
        let fresh = Flex::float_add(weight.clone(), Flex::float_mul_scalar(delta, 0.5.into()));
        assert_eq!(with_update, run(&fresh));
        assert_ne!(with_update, uncached);
        assert_eq!(run(&weight), uncached);
    }
}
