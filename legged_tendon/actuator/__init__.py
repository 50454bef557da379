"""The actuator model: one specification, two backends, and the effect library.

    actuator.modes        names and integer codes of the chain's modes
    actuator.spec         ActuatorSpec (built from a parameter file and a ChainUse), ChainUse
    actuator.numpy_chain  NumPy backend (float64): chain_step, controller_bound, run_chain (the workbench)
    actuator.warp_chain   Warp backend: WarpChain, the fused kernel the simulator runs
    actuator.effects      the effect library: each effect with a NumPy stage and a Warp stage

    spec = ActuatorSpec.build(load_actuator_params(path), ChainUse(control_type="P"))
    chain = WarpChain(spec, num_envs, device, dt=physics_dt)
    ref = chain_step(spec, q, qd, actions, tau_prev)
"""
