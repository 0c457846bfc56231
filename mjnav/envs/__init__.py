"""Environment front-ends over the simulation and the composer task: the dm_env
``make_env`` (:mod:`mjnav.envs.dm`), the TorchRL ``EnvBase``
(:mod:`mjnav.envs.torchrl_env`) and the Gymnasium env (:mod:`mjnav.envs.gym_env`)."""
