#!/usr/bin/env python3
"""An independent float64 NumPy implementation of the release's Masked IRL / LC-RL training loop
(`MaskedRL.train()` and `MEIRL_Lang.train()` as they execute; REFERENCE.md, "Reward model and
losses"), written for this project to measure the release's algorithm on inputs this project
builds, without PyTorch. It is a measurement tool, not part of the harness.

  check DIR     replay a recorded fixture (`release-trainer-multibatch/`, or with
                --float32-condition `release-trainer-real/`) with its recorded draws and print the
                relative error of every step's loss terms and of the parameters after each epoch
                against the release's own numbers, and fail past float64 precision (see check()).
  real ...      train one method on an imported real-robot dataset (`mirl import --layout
                real-robot`) with the release's protocol (its own NumPy draws), then print the
                win rates after pretraining (train preferences) and zero-shot (test preferences)
                as JSON.

Network (PyTorch layout, weight (out, in)): cond Linear(384 -> 128) on the frozen instruction
embedding, FiLM scale/shift Linear(128 -> 19), fc1 19 -> 128 ReLU, fc2 128 -> 256 Tanh, fc3
256 -> 128 Tanh, out 128 -> 1 per state; a trajectory's cost is the sum over its 21 states.
"""

import argparse
import json
import math
import os
import sys

import numpy as np

PARAMS = [
    "cond.weight", "cond.bias", "film_scale.weight", "film_scale.bias", "film_shift.weight",
    "film_shift.bias", "fc1.weight", "fc1.bias", "fc2.weight", "fc2.bias", "fc3.weight",
    "fc3.bias", "out.weight", "out.bias",
]
SHAPES = {
    "cond.weight": (128, 384), "cond.bias": (128,), "film_scale.weight": (19, 128),
    "film_scale.bias": (19,), "film_shift.weight": (19, 128), "film_shift.bias": (19,),
    "fc1.weight": (128, 19), "fc1.bias": (128,), "fc2.weight": (256, 128), "fc2.bias": (256,),
    "fc3.weight": (128, 256), "fc3.bias": (128,), "out.weight": (1, 128), "out.bias": (1,),
}
FEATURE_TEXT = [
    ("Stay away from the table surface.", "Stay close to the table surface."),
    ("Stay close to the human.", "Stay away from the human."),
    ("Stay close to the laptop.", "Stay away from the laptop."),
    ("Stay close to the human face.", "Stay away from the human face."),
    ("Keep the cup upside down.", "Keep the cup upright."),
]


def init_params(rng):
    """PyTorch's default Linear initialisation: U(-1/sqrt(in), 1/sqrt(in)) for weight and bias."""
    p = {}
    for name in PARAMS:
        layer = name.rsplit(".", 1)[0]
        fan_in = SHAPES[layer + ".weight"][1]
        bound = 1.0 / math.sqrt(fan_in)
        p[name] = rng.uniform(-bound, bound, SHAPES[name])
    return p


def oracle_mask(theta):
    """The release's theta_to_state_mask for 19-d states (REFERENCE.md, "Oracle state masks")."""
    m = np.zeros(19)
    if theta[0]:
        m[[2, 18]] = 1
    if theta[1] or theta[3]:
        m[[0, 1, 12, 13]] = 1
    if theta[2]:
        m[[0, 1, 15, 16]] = 1
    if theta[4]:
        m[9] = 1
    return m


def instruction(theta):
    """The clear instruction: the weighted features' sentences in feature order, joined."""
    return " ".join(FEATURE_TEXT[i][0 if t < 0 else 1] for i, t in enumerate(theta) if t != 0)


class Network:
    """The network on `params`. The condition layer runs in its parameters' dtype: float32 cond.*
    are the release's real-robot language encoder, a float32 Linear whose output is cast to the
    float64 of the rest (its gradient cast back to float32)."""

    def __init__(self, params, reverse_condition_rows=False):
        self.p = params
        # Sum the condition layer's gradient over the rows in reverse: the same gradient in exact
        # arithmetic, another float32 rounding (check --reverse-condition-rows: the f32 floor).
        self.reverse = reverse_condition_rows

    def forward(self, states, emb):
        """Per-state costs (n, T) of states (n, T, 19) under embeddings (n, 384), with the
        activations the backward pass needs."""
        p = self.p
        n, t, _ = states.shape
        emb = emb.astype(p["cond.weight"].dtype)
        cond = (emb @ p["cond.weight"].T + p["cond.bias"]).astype(states.dtype)
        gamma = cond @ p["film_scale.weight"].T + p["film_scale.bias"]
        beta = cond @ p["film_shift.weight"].T + p["film_shift.bias"]
        x = (gamma[:, None, :] * states + beta[:, None, :]).reshape(n * t, 19)
        h1 = np.maximum(x @ p["fc1.weight"].T + p["fc1.bias"], 0.0)
        h2 = np.tanh(h1 @ p["fc2.weight"].T + p["fc2.bias"])
        h3 = np.tanh(h2 @ p["fc3.weight"].T + p["fc3.bias"])
        y = h3 @ p["out.weight"][0] + p["out.bias"][0]
        cache = (states, emb, cond, gamma, x, h1, h2, h3)
        return y.reshape(n, t), cache

    def backward(self, gy, cache):
        """Parameter gradients for d loss / d per-state cost gy (n, T)."""
        p = self.p
        states, emb, cond, gamma, x, h1, h2, h3 = cache
        n, t, _ = states.shape
        gy = gy.reshape(n * t)
        g = {}
        g["out.weight"] = (gy @ h3)[None, :]
        g["out.bias"] = np.array([gy.sum()])
        gz3 = gy[:, None] * p["out.weight"][0][None, :] * (1.0 - h3 * h3)
        g["fc3.weight"] = gz3.T @ h2
        g["fc3.bias"] = gz3.sum(0)
        gz2 = (gz3 @ p["fc3.weight"]) * (1.0 - h2 * h2)
        g["fc2.weight"] = gz2.T @ h1
        g["fc2.bias"] = gz2.sum(0)
        gz1 = (gz2 @ p["fc2.weight"]) * (h1 > 0)
        g["fc1.weight"] = gz1.T @ x
        g["fc1.bias"] = gz1.sum(0)
        gx = (gz1 @ p["fc1.weight"]).reshape(n, t, 19)
        ggamma = (gx * states).sum(1)
        gbeta = gx.sum(1)
        g["film_scale.weight"] = ggamma.T @ cond
        g["film_scale.bias"] = ggamma.sum(0)
        g["film_shift.weight"] = gbeta.T @ cond
        g["film_shift.bias"] = gbeta.sum(0)
        gcond = ggamma @ p["film_scale.weight"] + gbeta @ p["film_shift.weight"]
        gcond = gcond.astype(p["cond.weight"].dtype)
        if self.reverse:
            gcond, emb = gcond[::-1], emb[::-1]
        g["cond.weight"] = gcond.T @ emb
        g["cond.bias"] = gcond.sum(0)
        return g


class Adam:
    """torch.optim.Adam with its defaults (betas 0.9 / 0.999, eps 1e-8, no weight decay), in
    each parameter's dtype. Its single-tensor CPU update, operation by operation (so that float32
    parameters round as torch rounds them): m.lerp_(g, 1 - beta1); v.mul_(beta2).addcmul_(g, g,
    1 - beta2); denom = v.sqrt() / sqrt(1 - beta2^t) + eps; p.addcdiv_(m, denom, -lr / (1 -
    beta1^t)), the Python-float scalars cast to the parameter's dtype."""

    def __init__(self, params, lr):
        self.p, self.lr, self.t = params, lr, 0
        self.m = {k: np.zeros_like(v) for k, v in params.items()}
        self.v = {k: np.zeros_like(v) for k, v in params.items()}

    def step(self, grads):
        self.t += 1
        c1, c2 = 1.0 - 0.9 ** self.t, 1.0 - 0.999 ** self.t
        for k, gk in grads.items():
            f = self.p[k].dtype.type
            gk = gk.astype(self.p[k].dtype)
            self.m[k] = self.m[k] + f(1.0 - 0.9) * (gk - self.m[k])
            self.v[k] = self.v[k] * f(0.999) + f(1.0 - 0.999) * gk * gk
            denom = np.sqrt(self.v[k]) / f(math.sqrt(c2)) + f(1e-8)
            self.p[k] = self.p[k] + f(-self.lr / c1) * self.m[k] / denom


def log_mean_exp(v):
    m = v.max()
    return m + math.log(np.exp(v - m).mean())


def batch_step(net, demo_states, demo_emb, demo_masks, sample_states, sample_emb, noise, lam):
    """One step's loss terms and gradients, as the release executes them: L_IRL with (B, 1)
    costs against (B,) detached q (the broadcast), plus lam * mean |c(perturbed) - c(demo)|
    with the perturbed copies repeat-major (copy r of demonstration j is row r * B + j)."""
    nd, ns = len(demo_states), len(sample_states)
    parts = [demo_states, sample_states]
    embs = [demo_emb, sample_emb]
    repeats = 0
    if noise is not None:
        repeats = noise.shape[0] // nd
        tiled = np.tile(demo_states, (repeats, 1, 1))
        mask = np.tile(demo_masks, (repeats, 1))[:, None, :]
        parts.append(tiled + noise * (1.0 - mask))
        embs.append(np.tile(demo_emb, (repeats, 1)))
    states = np.concatenate(parts)
    emb = np.concatenate(embs)
    state_costs, cache = net.forward(states, emb)
    c = state_costs.astype(np.float64).sum(1)
    cd, cs = c[:nd], c[nd:nd + ns]

    def side(costs):
        # log( mean_i e^{-c_i} * mean_j 1/q_j ), q = softmax(-c) detached, and its gradient.
        lse = log_mean_exp(-costs) + math.log(len(costs))
        log_inv_q = costs + lse
        value = log_mean_exp(-costs) + log_mean_exp(log_inv_q)
        weights = np.exp(-costs - log_mean_exp(-costs)) / len(costs)  # d value / d (-c_i)
        return value, -weights

    vd, gd_side = side(cd)
    vs, gs_side = side(cs)
    top = max(vd, vs)
    log_z = top + math.log(math.exp(vd - top) + math.exp(vs - top))
    wd, ws = math.exp(vd - log_z), math.exp(vs - log_z)
    irl = cd.mean() + log_z
    grad_c = np.zeros(len(c))
    grad_c[:nd] = 1.0 / nd + wd * gd_side
    grad_c[nd:nd + ns] = ws * gs_side
    mask_loss = 0.0
    if repeats:
        cp = c[nd + ns:]
        diff = cp - np.tile(cd, repeats)
        mask_loss = np.abs(diff).mean()
        sign = np.sign(diff) * lam / len(diff)
        grad_c[nd + ns:] += sign
        grad_c[:nd] -= sign.reshape(repeats, nd).sum(0)
    gy = np.repeat(grad_c[:, None], state_costs.shape[1], axis=1).astype(state_costs.dtype)
    grads = net.backward(gy, cache)
    # out.bias's gradient, sum(gy), is 0 in exact arithmetic (every term of grad_c cancels: the
    # loss is invariant to a constant added to every state cost), so what is computed is
    # rounding alone, bounded by (terms + the few operations behind each term) x unit roundoff x
    # sum |gy| (the standard bound on a floating-point sum).
    u = 2.0 ** -53 if gy.dtype == np.float64 else 2.0 ** -24
    bias_noise = (gy.size + 32) * u * float(np.abs(gy).sum())
    return irl, mask_loss, irl + lam * mask_loss, grads, bias_noise


def check(directory, float32_condition, reverse_condition_rows, embeddings, float32=False):
    """Replays DIR and fails past its precision. Float64 throughout (release-trainer-multibatch/):
    loss terms and parameters to 1e-9, out.bias to its rounding bound. With the release's float32
    condition layer (release-trainer-real/), its f32 rounding reaches everything after the first
    step, and Adam's per-entry normalisation amplifies it where a gradient entry nearly cancels;
    the tolerances are set from that floor, measured with --reverse-condition-rows (the same
    gradient summed in another order): loss terms 1.6e-5, cond.weight 3.8e-5, cond.bias 1.7e-5,
    every other parameter 6.4e-6 (this run, NumPy's order: 1.6e-6, 7.0e-6, 6.0e-7, 5.6e-8)."""
    e = json.load(open(os.path.join(directory, "expected.json")))
    load = lambda *parts: np.load(os.path.join(directory, *parts))
    pool = load("inputs", "pool_states.npy")
    emb = load("inputs", "instruction_embeddings.npy")
    masks = load("inputs", "masks.npy")
    demos = load("inputs", "demos.npy")
    params = {k: load("init", k + ".npy").astype(np.float64) for k in PARAMS}
    noise_dtype = np.float64
    if float32:
        # The release's arithmetic in float32 (cost reductions float64, as `real --dtype
        # float32`): a measurement of what f32 alone does to these numbers, never a failure.
        params = {k: v.astype(np.float32) for k, v in params.items()}
        pool, emb, masks = (a.astype(np.float32) for a in (pool, emb, masks))
        noise_dtype = np.float32
    elif float32_condition:
        for k in ("cond.weight", "cond.bias"):
            params[k] = params[k].astype(np.float32)
    net = Network(params, reverse_condition_rows)
    opt = Adam(params, e["lr"])
    loss_tol, cond_tol, param_tol = (5e-5, 1e-4, 2e-5) if float32_condition else (1e-9, 1e-9, 1e-9)
    if float32:
        loss_tol = cond_tol = param_tol = math.inf
    worst_loss, k = 0.0, 0
    worst_noise, bias_drift_bound = 0.0, 0.0
    for epoch in range(e["epochs"]):
        b = 0
        while os.path.isdir(os.path.join(directory, "draws", f"e{epoch}b{b}")):
            d = load("draws", f"e{epoch}b{b}", "demos.npy")
            s = load("draws", f"e{epoch}b{b}", "samples.npy")
            noise = load("draws", f"e{epoch}b{b}", "noise.npy").astype(noise_dtype)
            noise = noise.reshape(-1, *noise.shape[2:])
            pairs = demos[d]
            irl, mask, total, grads, bias_noise = batch_step(
                net, pool[pairs[:, 0]], emb[pairs[:, 1]], masks[pairs[:, 1]],
                pool[s[:, 0]], emb[s[:, 1]], noise, e["lambda"])
            # An Adam step moves a parameter by at most lr x |m_hat| / eps, and |m_hat| is at most
            # the largest gradient so far: for out.bias, whose gradient is rounding, the bound
            # on each side's drift; the two sides can drift apart by twice its sum.
            worst_noise = max(worst_noise, bias_noise)
            bias_drift_bound += 2.0 * e["lr"] * worst_noise / 1e-8
            want = e["steps"][k]
            for got, key in [(irl, "maxent_loss"), (mask, "masked_loss"), (total, "loss")]:
                r = abs(got - want[key]) / abs(want[key])
                worst_loss = max(worst_loss, r)
                print(f"step {k} (epoch {epoch}, batch {b}): {key} {got:.12f} vs "
                      f"{want[key]:.12f} ({r:.1e})")
            opt.step(grads)
            b, k = b + 1, k + 1
        errors = []
        for name in PARAMS:
            w = load(f"after-epoch{epoch}", name + ".npy")
            errors.append(np.linalg.norm(params[name] - w) / max(np.linalg.norm(w), 1e-300))
        print(f"after epoch {epoch}: " + ", ".join(f"{n} {r:.1e}" for n, r in zip(PARAMS, errors)))
        # out.bias: its exact gradient is 0, so both sides feed Adam rounding alone and it
        # drifts differently on each side (with this NumPy and CPU by 1e-6 relative); it is
        # checked against the drift bound, every other parameter to its tolerance.
        for name, r in zip(PARAMS, errors):
            tol = cond_tol if name.startswith("cond.") else param_tol
            if name != "out.bias" and r > tol:
                sys.exit(f"{name} after epoch {epoch} differs: {r:.2e} (tolerance {tol:.0e})")
        gap = abs(float(params["out.bias"][0] - load(f"after-epoch{epoch}", "out.bias.npy")[0]))
        print(f"after epoch {epoch}: out.bias apart by {gap:.1e}, rounding bound {bias_drift_bound:.1e}")
        if gap > bias_drift_bound and not float32:
            sys.exit(f"out.bias after epoch {epoch} differs by {gap:.2e}, more than rounding "
                     f"({bias_drift_bound:.2e})")
    if worst_loss > loss_tol:
        sys.exit(f"loss terms differ: {worst_loss:.2e} (tolerance {loss_tol:.0e})")
    wins = e.get("win_rate_after_last_epoch")
    if wins:
        # The release's evaluate() with the replayed parameters: per preference, its win rate to
        # one test pair. A pair's order flips at a near-tie of its two costs; at the f32 floor
        # (--reverse-condition-rows) 2 of the 43 x 165 orders flip, one pair each in two test
        # preferences; in NumPy's order none does. The train preferences' instructions are the
        # fixture's; the test ones' need --embeddings.
        states = load("inputs", "test_states.npy")
        features = load("inputs", "test_features.npy")
        embed = dict(zip(e["instructions"], emb))
        if embeddings:
            texts = json.load(open(embeddings + ".json"))["texts"]
            embed.update(zip(texts, np.load(embeddings + ".npy").astype(np.float64)))
        sets = [("train_preferences", e["thetas"])]
        if embeddings:
            sets.append(("test_preferences", e["test_thetas"]))
        for name, thetas in sets:
            prefs = [("_".join(str(int(v)) for v in t), tuple(t)) for t in thetas]
            got = list(win_rates(net, states, features, prefs, embed).values())
            want = wins[name]
            pairs = len(states) // 2
            off = [(k, g, w) for k, (g, w) in enumerate(zip(got, want)) if g != w]
            print(f"win rates after epoch {e['epochs']} ({name}): {len(got) - len(off)} of "
                  f"{len(got)} equal, mean {np.mean(got):.4f} vs {np.mean(want):.4f}")
            if len(got) != len(want) or any(abs(g - w) * pairs > 1 + 1e-9 for _, g, w in off):
                sys.exit(f"{name}: win rates differ by more than one pair (index, got, want): "
                         f"{off}")
    print("release-trainer check: passed")


def win_rates(net, states, features, prefs, embed):
    """Per preference, the share of consecutive test pairs whose learned cost order agrees with
    theta . phi (the release's evaluate())."""
    out = {}
    for key, theta in prefs:
        e = np.repeat(embed[instruction(theta)][None, :], len(states), axis=0)
        lc = net.forward(states, e)[0].sum(1).reshape(-1, 2)
        gt = (features @ np.array(theta, dtype=np.float64)).reshape(-1, 2)
        out[key] = float(np.mean((gt[:, 0] > gt[:, 1]) == (lc[:, 0] > lc[:, 1])))
    return out


def real(args):
    manifest = json.load(open(os.path.join(args.data, "manifest.json")))
    train_states = np.load(os.path.join(args.data, "train", "states.npy")).astype(args.dtype)
    test_states = np.load(os.path.join(args.data, "test", "states.npy")).astype(args.dtype)
    test_raw = np.load(os.path.join(args.data, "test", "features.npy"))
    scaling = manifest["scaling"]
    lo, hi = np.array(scaling["min"]), np.array(scaling["max"])
    test_features = (test_raw - lo) / (hi - lo)
    pool = np.array(manifest["split"]["train"])
    demo_table = np.load(os.path.join(args.data, "demos.npy"))
    row_of = {k: i for i, k in enumerate(manifest["demo_preferences"])}
    split = json.load(open(args.split))
    parse = lambda k: tuple(int(v) for v in k.split("_"))
    if "train_thetas" in split:  # the release's splits/real_preference_split.json
        key_of = lambda t: "_".join(str(int(v)) for v in t)
        train_keys = [key_of(t) for t in split["train_thetas"]]
        test_keys = [key_of(t) for t in split["test_thetas"]]
    else:
        train_keys, test_keys = split["train"], split["test"]
    texts = json.load(open(args.embeddings + ".json"))["texts"]
    vectors = np.load(args.embeddings + ".npy").astype(args.dtype)
    embed = dict(zip(texts, vectors))
    # Demonstrations: the recorded ones of each train preference (first 24), as (trajectory,
    # preference) pairs; the contrast pool is every (pool trajectory, train preference) pair,
    # k = h * len(pool) + t as the release stacks it.
    demo_traj, demo_pref = [], []
    for h, key in enumerate(train_keys):
        row = demo_table[row_of[key]] if key in row_of else np.array([], dtype=np.int64)
        for t in row[row >= 0][: args.demos]:
            demo_traj.append(int(t))
            demo_pref.append(h)
    demo_traj, demo_pref = np.array(demo_traj), np.array(demo_pref)
    thetas = [parse(k) for k in train_keys]
    pref_emb = np.stack([embed[instruction(t)] for t in thetas])  # in args.dtype
    pref_mask = np.stack([oracle_mask(t) for t in thetas])
    rng = np.random.default_rng(args.seed)
    params = {k: v.astype(args.dtype) for k, v in init_params(rng).items()}
    for k in ("cond.weight", "cond.bias"):  # the release's float32 language encoder
        params[k] = params[k].astype(np.float32)
    net = Network(params)
    opt = Adam(params, args.lr)
    nd, npool, bs = len(demo_traj), len(pool) * len(train_keys), args.batch_size
    masked = args.method == "masked-oracle"
    rec = args.record
    steps = []
    if rec:
        # The run in the layout of release-trainer-real/ (README there), so that this project's
        # replay of that fixture can replay it: inputs, initial parameters, every draw, the loss
        # terms of every step and the parameters after each recorded epoch.
        position = {int(t): k for k, t in enumerate(pool)}
        save = lambda arr, *parts: (os.makedirs(os.path.join(rec, *parts[:-1]), exist_ok=True),
                                    np.save(os.path.join(rec, *parts), arr))
        save(train_states[pool].astype(np.float64), "inputs", "pool_states.npy")
        save(pref_emb.astype(np.float64), "inputs", "instruction_embeddings.npy")
        save(np.stack([[position[int(t)] for t in demo_traj], demo_pref], 1).astype(np.int64),
             "inputs", "demos.npy")
        save(pref_mask.astype(np.float64), "inputs", "masks.npy")
        for k, v in params.items():
            save(v.astype(np.float64), "init", k + ".npy")
    for epoch in range(args.epochs):
        demo_perm = rng.permutation(nd)
        train_perm = rng.permutation(npool)
        losses = []
        for b, i in enumerate(range(0, nd, bs)):
            d = demo_perm[i:i + bs]
            s = train_perm[i:i + bs]
            if len(s) < bs:
                s = np.concatenate([s, rng.integers(0, npool, bs - len(s))])
            st, sp = pool[s % len(pool)], s // len(pool)
            noise = rng.standard_normal((10 * len(d), 21, 19)) if masked else None
            if noise is not None:
                # As the release-trainer-real fixture: values rounded to float32 before use.
                noise = noise.astype(np.float32).astype(args.dtype) if rec else noise.astype(args.dtype)
            if rec and epoch < args.record_epochs:
                draw = os.path.join("draws", f"e{epoch}b{b}")
                save(d.astype(np.int64), draw, "demos.npy")
                save(np.stack([s % len(pool), s // len(pool)], 1).astype(np.int64), draw,
                     "samples.npy")
                save(noise.reshape(10, len(d), 21, 19).astype(np.float32), draw, "noise.npy")
            irl, mask, total, grads, _ = batch_step(
                net, train_states[demo_traj[d]], pref_emb[demo_pref[d]], pref_mask[demo_pref[d]],
                train_states[st], pref_emb[sp], noise, args.lam if masked else 0.0)
            opt.step(grads)
            losses.append((irl, mask))
            steps.append({"demos": int(len(d)), "maxent_loss": float(irl),
                          "masked_loss": float(mask), "loss": float(total)})
        if rec and epoch < args.record_epochs:
            for k, v in params.items():
                save(v.astype(np.float64), f"after-epoch{epoch}", k + ".npy")
        if args.probe_every and (epoch + 1) % args.probe_every == 0:
            # The loss terms on every demonstration and batch_size pool samples, drawn from a
            # generator of their own (training's draws unchanged), under both readings of the
            # release's L_IRL line: as executed (the (B, 1) / (B,) broadcast) and as it reads
            # (elementwise, the importance-sampled log partition of the paper).
            probe_rng = np.random.default_rng([args.seed, epoch + 1])
            s = probe_rng.permutation(npool)[:bs]
            costs = lambda states, e: net.forward(states, e)[0].astype(np.float64).sum(1)
            cd = costs(train_states[demo_traj], pref_emb[demo_pref])
            cs = costs(train_states[pool[s % len(pool)]], pref_emb[s // len(pool)])
            lse = lambda v: log_mean_exp(v) + math.log(len(v))
            executed = lambda c: log_mean_exp(-c) + log_mean_exp(c + lse(-c))
            both = lambda f: cd.mean() + np.logaddexp(f(cd), f(cs))
            elementwise = lambda c: lse(-c)
            print(json.dumps({"probe_epoch": epoch + 1, "l_irl_executed": float(both(executed)),
                              "l_irl_elementwise": float(both(elementwise)),
                              "mean_demo_cost": float(cd.mean()),
                              "mean_pool_cost": float(cs.mean()),
                              "demo_cost_range": [float(cd.min()), float(cd.max())],
                              "pool_cost_range": [float(cs.min()), float(cs.max())]}),
                  file=sys.stderr, flush=True)
        if (epoch + 1) % 10 == 0:
            irl, mask = np.mean(losses, axis=0)
            print(f"epoch {epoch + 1}: L_IRL {irl:.4f}, masking loss {mask:.3e}", file=sys.stderr,
                  flush=True)
    prefs = lambda keys: [(k, parse(k)) for k in keys]
    pre = win_rates(net, test_states, test_features, prefs(train_keys), embed)
    zero = win_rates(net, test_states, test_features, prefs(test_keys), embed)
    if rec:
        n = min(args.epochs, args.record_epochs)
        json.dump({
            "epochs": n, "batch_size": bs, "lambda": args.lam if masked else 0.0,
            "mask_repeats": 10, "lr": args.lr, "steps": steps[: n * len(range(0, nd, bs))],
            "instructions": [instruction(t) for t in thetas], "thetas": [list(t) for t in thetas],
            "test_thetas": [list(parse(k)) for k in test_keys],
            "win_rate_after_last_epoch": {"train": pre, "test": zero} if n == args.epochs else None,
            "seed": args.seed, "dtype": args.dtype,
        }, open(os.path.join(rec, "expected.json"), "w"))
    print(json.dumps({
        "method": args.method, "seed": args.seed, "dtype": args.dtype, "epochs": args.epochs, "demos": int(nd),
        "pretrain": float(np.mean(list(pre.values()))),
        "zero_shot": float(np.mean(list(zero.values()))),
        "pretrain_per_preference": pre, "zero_shot_per_preference": zero,
    }))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check")
    c.add_argument("dir")
    c.add_argument("--float32-condition", action="store_true",
                   help="run the condition layer in float32, as the release's real-robot "
                        "language encoder (release-trainer-real/)")
    c.add_argument("--embeddings", help="embedding table path without extension: also check the "
                   "test preferences' win rates (their instructions are not in the fixture)")
    c.add_argument("--float32", action="store_true",
                   help="every array in float32 (cost reductions float64): print what float32 "
                        "arithmetic alone misses the fixture by, without failing")
    c.add_argument("--reverse-condition-rows", action="store_true",
                   help="sum the condition layer's gradient in reverse row order (measures the "
                        "float32 floor the tolerances are set from)")
    r = sub.add_parser("real")
    r.add_argument("--data", required=True, help="an imported real-robot dataset directory")
    r.add_argument("--split", required=True,
                   help="the release's real_preference_split.json, or JSON "
                        '{"train": [keys], "test": [keys]}')
    r.add_argument("--embeddings", required=True, help="embedding table path without extension")
    r.add_argument("--method", choices=["lcrl", "masked-oracle"], required=True)
    r.add_argument("--seed", type=int, required=True)
    r.add_argument("--epochs", type=int, default=100)
    r.add_argument("--demos", type=int, default=24)
    r.add_argument("--batch-size", type=int, default=512)
    r.add_argument("--lr", type=float, default=1e-3)
    r.add_argument("--lam", type=float, default=1.0)
    r.add_argument("--dtype", choices=["float64", "float32"], default="float64",
                   help="float64 as the release; float32 runs the network and Adam in f32 "
                        "(loss reductions stay float64, as this project's learner)")
    r.add_argument("--probe-every", type=int, default=0,
                   help="every N epochs print (stderr, JSON) L_IRL on every demonstration and "
                        "batch_size pool samples under both readings of the release's line, "
                        "and the mean and range of the costs")
    r.add_argument("--record", help="write the run's inputs, draws, loss terms and parameters "
                   "here, in the layout of release-trainer-real/")
    r.add_argument("--record-epochs", type=int, default=1 << 30,
                   help="record the draws and parameters of the first N epochs only")
    a = ap.parse_args()
    if a.cmd == "check":
        check(a.dir, a.float32_condition, a.reverse_condition_rows, a.embeddings, a.float32)
    else:
        real(a)


if __name__ == "__main__":
    main()
