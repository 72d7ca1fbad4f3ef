"""numpy's legacy RandomState draws, as JSON on stdout, for tests/dmc_rng.rs.

Every float is written as the integer of its IEEE-754 bits (exact, whatever the JSON parser).
Each sequence starts from a fresh RandomState(seed). Array draws (size=n) are checked here to
equal n scalar calls, so the Rust side may compare either form against them.
"""

import json
import struct
import sys

import numpy as np

SEEDS = [0, 1, 42, 12345, 4294967295]


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def fbits(xs):
    return [bits(x) for x in xs]


def same_scalar(seed, array, scalar_call, key=bits):
    r = np.random.RandomState(seed)
    scalars = [scalar_call(r) for _ in range(len(array))]
    if [key(x) for x in scalars] != [key(x) for x in array]:
        sys.exit(f"seed {seed}: numpy's size=n draws differ from n scalar calls")


def state(r):
    name, key, pos, has_gauss, gauss = r.get_state()
    assert name == "MT19937"
    return {
        "key": [int(k) for k in key],
        "pos": int(pos),
        "has_gauss": bool(has_gauss),
        "gauss": bits(gauss),
    }


def per_seed(seed):
    new = lambda: np.random.RandomState(seed)
    out = {"seed": seed, "state_after_seed": state(new())}

    out["random_sample"] = fbits(new().random_sample(20))
    same_scalar(seed, new().random_sample(20), lambda r: r.random_sample())

    out["uniform"] = fbits(new().uniform(-3.5, 2.0, 20))
    same_scalar(seed, new().uniform(-3.5, 2.0, 20), lambda r: r.uniform(-3.5, 2.0))

    r = new()
    out["standard_normal"] = fbits(r.standard_normal(21))
    # After an odd count the second value of the last pair is cached.
    out["state_after_normals"] = state(r)
    same_scalar(seed, new().standard_normal(21), lambda r: r.standard_normal())

    out["normal"] = fbits(new().normal(0.5, 2.5, 7))

    r = new()
    inter = []
    for _ in range(3):
        inter += [r.uniform(-3.5, 2.0), r.randn(), r.uniform(), r.randn(), r.randn()]
        inter += [r.uniform(-3.5, 2.0)]
    out["interleaved"] = fbits(inter)

    for name, (lo, hi) in {
        "randint_0_7": (0, 7),
        "randint_m5_1000000007": (-5, 1000000007),
        "randint_wide": (-(2**62), 2**62),
        "randint_full": (-(2**63), 2**63 - 1),
    }.items():
        arr = new().randint(lo, hi, size=20)
        assert arr.dtype == np.int64
        out[name] = [int(v) for v in arr]
        same_scalar(seed, arr, lambda r: r.randint(lo, hi), key=int)
    return out


def main():
    print(json.dumps({"numpy": np.__version__, "seeds": [per_seed(s) for s in SEEDS]}))


if __name__ == "__main__":
    main()
