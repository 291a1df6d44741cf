"""Run under torchrun by test_distributed.py: a few DDP steps, then dump this rank's weights."""

import hashlib
import sys
from pathlib import Path

import torch

from service.policy.network import PolicyConfig
from service.training.trainer import TrainConfig, Trainer

if __name__ == "__main__":
    out = Path(sys.argv[1])
    config = TrainConfig(
        n_min=8,
        n_max=14,
        m_min=2,
        m_max=3,
        batch_size=2,
        samples=2,
        imitation_steps=2,
        imitation_batch_size=2,
        rl_steps=2,
        eval_every=1,
        eval_instances=4,
        save_every=1000,
        reward_workers=0,
        architecture=PolicyConfig(hidden_dim=16, num_layers=2, neighbours=4),
    )
    trainer = Trainer(config, out / "run", quiet=True)
    trainer.run()
    digest = hashlib.sha256()
    for key, value in sorted(trainer.network.state_dict().items()):
        digest.update(key.encode())
        digest.update(value.numpy().tobytes())
    rank = torch.distributed.get_rank()
    (out / f"rank{rank}.sha256").write_text(digest.hexdigest())
    trainer.close()
    torch.distributed.destroy_process_group()
