"""Reference numbers for rlforge-nn's tests, produced with PyTorch (CPU, float32 unless noted)
and stable-baselines3's RMSpropTFLike.

    python3 -m venv venv && venv/bin/pip install torch stable-baselines3
    venv/bin/python crates/rlforge-nn/scripts/torch_reference.py

Prints Rust constants that are pasted into src/optim.rs and src/init.rs tests.
"""
import torch
from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike

P0 = [0.5, -1.0, 2.0, 0.0, 3.0]
GRADS = [
    [0.1, -0.2, 0.3, 0.0, 5.0],
    [0.4, 0.1, -0.5, 0.0, -5.0],
    [-0.3, 0.25, 0.05, 1e-4, 2.0],
    [0.2, -0.6, 0.7, -1e-4, 0.0],
]


def run(make):
    p = torch.nn.Parameter(torch.tensor(P0, dtype=torch.float32))
    opt = make([p])
    out = []
    for g in GRADS:
        p.grad = torch.tensor(g, dtype=torch.float32)
        opt.step()
        out.append(p.detach().clone().tolist())
    return out


def emit(name, rows):
    print(f"const {name}: [[f32; 5]; 4] = [")
    for r in rows:
        print("    [" + ", ".join(f"{v:.9e}" for v in r) + "],")
    print("];")


emit("ADAM_DEFAULT", run(lambda ps: torch.optim.Adam(ps, lr=1e-3)))
emit("ADAM_CLEANRL", run(lambda ps: torch.optim.Adam(ps, lr=2.5e-4, eps=1e-5)))
emit("RMSPROP_TORCH", run(lambda ps: torch.optim.RMSprop(ps, lr=1e-2, alpha=0.99, eps=1e-8)))
emit("RMSPROP_TORCH_MOMENTUM", run(lambda ps: torch.optim.RMSprop(ps, lr=1e-2, momentum=0.9)))
emit("RMSPROP_TORCH_CENTERED", run(lambda ps: torch.optim.RMSprop(ps, lr=1e-2, centered=True)))
emit("RMSPROP_TF_LIKE", run(lambda ps: RMSpropTFLike(ps, lr=7e-4, alpha=0.99, eps=1e-5)))
emit("RMSPROP_TF_LIKE_MOMENTUM", run(lambda ps: RMSpropTFLike(ps, lr=7e-4, alpha=0.99, eps=1e-5, momentum=0.5)))
emit("SGD_PLAIN", run(lambda ps: torch.optim.SGD(ps, lr=0.1)))
emit("SGD_MOMENTUM", run(lambda ps: torch.optim.SGD(ps, lr=0.1, momentum=0.9)))
emit("SGD_NESTEROV", run(lambda ps: torch.optim.SGD(ps, lr=0.1, momentum=0.9, nesterov=True)))

# clip_grad_norm_ over two tensors.
a = torch.nn.Parameter(torch.zeros(3)); b = torch.nn.Parameter(torch.zeros(2))
a.grad = torch.tensor([3.0, -4.0, 12.0]); b.grad = torch.tensor([0.5, -0.25])
n = torch.nn.utils.clip_grad_norm_([a, b], max_norm=0.5)
print(f"// clip_grad_norm_: total {n.item():.9e} clipped {a.grad.tolist() + b.grad.tolist()}")

# orthogonal_ body for a 3x4 weight (rows < cols), in float64.
G = torch.tensor([[0.5, -1.2, 0.3, 2.0], [-0.7, 0.1, 1.5, -0.4], [1.1, 0.9, -0.6, 0.2]], dtype=torch.float64)
q, r = torch.linalg.qr(G.T)
q *= torch.diag(r, 0).sign()
print("const TORCH_Q_3X4: [f64; 12] = [" + ", ".join(f"{v:.17e}" for v in q.T.flatten().tolist()) + "];")
