# Reference numbers for crates/ppo/tests/adam_torch.rs: PyTorch's Adam + global gradient-norm clip.
#
# Regenerate (from the repository root; any CPU-only PyTorch >= 2.0 and numpy, in a throwaway venv
# outside the repo):
#
#     python3 -m venv /tmp/torchenv && /tmp/torchenv/bin/pip install torch numpy
#     /tmp/torchenv/bin/python crates/ppo/tests/data/adam_reference.py
#
# It writes crates/ppo/tests/data/adam_torch.json next to itself; the PyTorch and numpy versions
# used are recorded in that file ("torch_version", "numpy_version").
#
# What it does, per scenario: two parameter tensors of different shapes (w [2, 3], b [4]), fixed
# initial values and per-step gradients drawn from numpy with a fixed seed (float32, stored in the
# JSON so the Rust test feeds the very same numbers), then for every step
#     p.grad = g_t;  total_norm = clip_grad_norm_(params, max_norm);  opt.step()
# with torch.optim.Adam (foreach=False: the plain per-tensor loop). The JSON holds, per step, the
# total norm before clipping (what clip_grad_norm_ returns), both parameters after the step and
# Adam's exp_avg / exp_avg_sq.
#
# A step where a parameter "gets no gradient" is fed to PyTorch as a *zero* gradient
# (p.grad = zeros), which is the rule of our Adam (crates/ppo/src/adam.rs). PyTorch treats
# p.grad = None differently: it skips the parameter altogether (no moment decay, no step-count
# increment, no update). That variant is also computed and stored ("params_if_none_grad") so the
# Rust test can check that the two rules really differ on these inputs.
import json
import os

import numpy as np
import torch

SHAPES = {"w": (2, 3), "b": (4,)}
STEPS = 12


def draw(seed, grad_scales, zero_steps):
    """Initial values and gradients (float32) for one scenario."""
    rng = np.random.default_rng(seed)
    init = {k: rng.standard_normal(s).astype(np.float32) for k, s in SHAPES.items()}
    grads = []
    for t in range(STEPS):
        step = {}
        for k, s in SHAPES.items():
            g = (rng.standard_normal(s) * grad_scales[t]).astype(np.float32)
            if t in zero_steps.get(k, ()):
                g = None  # no gradient this step
            step[k] = g
        grads.append(step)
    return init, grads


def run(init, grads, cfg, none_as_none):
    params = {k: torch.nn.Parameter(torch.tensor(v)) for k, v in init.items()}
    order = list(SHAPES)
    opt = torch.optim.Adam(
        [params[k] for k in order],
        lr=cfg["lr"],
        betas=(cfg["beta1"], cfg["beta2"]),
        eps=cfg["eps"],
        foreach=False,
    )
    out = []
    for step in grads:
        for k in order:
            g = step[k]
            if g is None:
                params[k].grad = None if none_as_none else torch.zeros_like(params[k])
            else:
                params[k].grad = torch.tensor(g)
        with_grad = [params[k] for k in order if params[k].grad is not None]
        if cfg["max_grad_norm"] is None:
            # clip_grad_norm_'s own norm (norm of the per-tensor 2-norms), no clipping.
            norms = [torch.linalg.vector_norm(p.grad, 2.0) for p in with_grad]
            total = torch.linalg.vector_norm(torch.stack(norms), 2.0)
        else:
            total = torch.nn.utils.clip_grad_norm_(with_grad, cfg["max_grad_norm"])
        opt.step()
        rec = {"total_norm": float(total)}
        for k in order:
            rec[k] = params[k].detach().numpy().reshape(-1).tolist()
            st = opt.state.get(params[k], {})
            if st:
                rec[k + "_exp_avg"] = st["exp_avg"].numpy().reshape(-1).tolist()
                rec[k + "_exp_avg_sq"] = st["exp_avg_sq"].numpy().reshape(-1).tolist()
        out.append(rec)
    return out


SCENARIOS = [
    # (a) the clip never acts (every total norm is far below max_norm): Adam alone, with PyTorch's
    # clip_grad_norm_ multiplying by exactly 1.
    {
        "name": "clip_inactive",
        "seed": 1,
        "config": {"lr": 0.01, "beta1": 0.9, "beta2": 0.999, "eps": 1e-5, "max_grad_norm": 100.0},
        "grad_scales": [1.0, 0.5, 2.0, 1.0, 0.2, 3.0, 1.0, 0.7, 1.5, 0.1, 1.0, 2.5],
        "zero_steps": {},
    },
    # (a') no clip at all and non-default betas (a wrong beta is visible at once).
    {
        "name": "no_clip_other_betas",
        "seed": 2,
        "config": {"lr": 0.05, "beta1": 0.8, "beta2": 0.95, "eps": 1e-5, "max_grad_norm": None},
        "grad_scales": [1.0, 0.3, 2.0, 0.05, 1.0, 1.0, 4.0, 0.5, 1.0, 0.02, 1.0, 1.0],
        "zero_steps": {},
    },
    # (b) the clip (0.5, the DAC/SA setting) acts on some steps only: the scales put the total norm
    # (about 3 * scale for these 10 numbers) above 0.5 on steps 0, 2, 4, 5, 8, 11 (0-based).
    {
        "name": "clip_active_some_steps",
        "seed": 3,
        "config": {"lr": 0.01, "beta1": 0.9, "beta2": 0.999, "eps": 1e-5, "max_grad_norm": 0.5},
        "grad_scales": [1.0, 0.05, 0.6, 0.1, 2.0, 0.3, 0.02, 0.12, 5.0, 0.08, 0.1, 0.4],
        "zero_steps": {},
    },
    # (c) b gets no gradient on steps 2, 3, 7 and w on step 5 (0-based; zero gradients for PyTorch),
    # with the clip active on some steps; tiny gradients on step 9 make eps matter.
    {
        "name": "missing_gradients",
        "seed": 4,
        "config": {"lr": 0.01, "beta1": 0.9, "beta2": 0.999, "eps": 1e-5, "max_grad_norm": 0.5},
        "grad_scales": [0.1, 1.0, 0.1, 0.05, 1.0, 0.2, 0.1, 0.15, 0.05, 1e-5, 0.1, 1.0],
        "zero_steps": {"b": (2, 3, 7), "w": (5,)},
    },
]


def main():
    torch.manual_seed(0)
    scenarios = []
    for sc in SCENARIOS:
        init, grads = draw(sc["seed"], sc["grad_scales"], sc["zero_steps"])
        steps = run(init, grads, sc["config"], none_as_none=False)
        entry = {
            "name": sc["name"],
            "config": sc["config"],
            "shapes": {k: list(s) for k, s in SHAPES.items()},
            "init": {k: v.reshape(-1).tolist() for k, v in init.items()},
            # Per step and parameter: the gradient, or null where the parameter gets none.
            "grads": [
                {k: (None if g is None else g.reshape(-1).tolist()) for k, g in step.items()}
                for step in grads
            ],
            "steps": steps,
        }
        if sc["zero_steps"]:
            none = run(init, grads, sc["config"], none_as_none=True)
            entry["params_if_none_grad"] = [{k: rec[k] for k in SHAPES} for rec in none]
        scenarios.append(entry)
    doc = {
        "generated_by": "crates/ppo/tests/data/adam_reference.py",
        "torch_version": torch.__version__,
        "numpy_version": np.__version__,
        "adam": "torch.optim.Adam(foreach=False) after torch.nn.utils.clip_grad_norm_",
        "scenarios": scenarios,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "adam_torch.json")
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    print(f"wrote {path} with torch {torch.__version__}")


if __name__ == "__main__":
    main()
