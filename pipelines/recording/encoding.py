"""How the simulator's state goes into an episode log: the state signatures and their offsets, the binary
``/sim/step`` records (:data:`~pipelines.recording.schema.STEP_LAYOUT`), the full-state ``/sim/reset`` records,
and the check that finds a state change made outside ``mj_step`` (a teleport without ``state_reset``)."""

from __future__ import annotations

import base64

import numpy as np

from pipelines.recording.schema import FLAG_INPUTS, FLAG_STATE, STEP_HEADER, _index, _mj, _sigs, _sub_slices


class StateEncoder:
    """The last logged state of one model (``cur``, ``prev``: full-signature vectors) and its encodings."""

    def __init__(self, model, data, state_every: int):
        mj = _mj()
        self.model = model
        self.state_every = int(state_every)
        self.dt = float(model.opt.timestep)
        self._check_continuity = int(model.opt.integrator) != int(mj.mjtIntegrator.mjINT_RK4)
        self.step_sig, self.input_sig, self.full_sig, self._cont_sig = _sigs()
        s = _sub_slices(model, self.full_sig)
        self.n_full = mj.mj_stateSize(model, self.full_sig)
        self.cur = np.zeros(self.n_full)
        self.prev = np.zeros(self.n_full)
        self._vtmp = np.zeros(model.nv)
        self._tmp_cont = np.zeros(mj.mj_stateSize(model, self._cont_sig))
        S = mj.mjtState
        self._sl_time = s[int(S.mjSTATE_TIME)]
        self._sl_qpos = s[int(S.mjSTATE_QPOS)]
        self._sl_qvel = s[int(S.mjSTATE_QVEL)]
        self._sl_ctrl = s[int(S.mjSTATE_CTRL)]
        self._cont_idx = [sl for bit, sl in s.items() if self._cont_sig & bit]
        self._step_ix = _index([sl for bit, sl in s.items() if self.step_sig & bit])
        self._input_ix = _index([sl for bit, sl in s.items() if self.input_sig & bit])
        self.capture(data)

    @property
    def n_step_state(self) -> int:
        return _mj().mj_stateSize(self.model, self.step_sig)

    @property
    def n_input(self) -> int:
        return _mj().mj_stateSize(self.model, self.input_sig)

    def capture(self, data) -> None:
        """Take the full state of ``data`` as the last logged one (the initial state, a reset)."""
        _mj().mj_getState(self.model, data, self.cur, self.full_sig)
        self.prev[:] = self.cur
        self._inputs_prev_b = self.cur[self._input_ix].tobytes()

    def changed_outside_step(self, data) -> bool:
        """The state of ``data`` differs (exactly) from the last one logged in what only ``mj_step`` may change;
        then it is captured (log a reset)."""
        mj = _mj()
        mj.mj_getState(self.model, data, self._tmp_cont, self._cont_sig)
        idx = self._cont_idx
        logged = np.concatenate([self.prev[s] for s in idx]) if idx else np.zeros(0)
        if np.array_equal(self._tmp_cont, logged):
            return False
        self.capture(data)
        return True

    def step(self, data, n: int) -> tuple[bytes, float, bool]:
        """The ``/sim/step`` record of step ``n`` (the controls; the state every ``state_every`` steps; the inputs
        when they changed), its time [s] and whether something other than ``mj_step`` changed the state before
        it (then log a reset with the state after it, to keep the log replayable)."""
        mj = _mj()
        cur, prev = self.cur, self.prev
        mj.mj_getState(self.model, data, cur, self.full_sig)
        t = float(cur[0])  # mjSTATE_TIME comes first
        flags = 0
        parts = [b"", cur[self._sl_ctrl].tobytes()]
        if n % self.state_every == 0:
            flags |= FLAG_STATE
            parts.append(cur[self._step_ix].tobytes())
        if self._input_ix.size:
            inputs = cur[self._input_ix].tobytes()
            if inputs != self._inputs_prev_b:
                flags |= FLAG_INPUTS
                parts.append(inputs)
                self._inputs_prev_b = inputs
        parts[0] = STEP_HEADER.pack(n, t, flags)
        jump = t != float(prev[0]) + self.dt
        if not jump and self._check_continuity and self.model.nv:
            v = self._vtmp
            mj.mj_differentiatePos(self.model, v, self.dt, prev[self._sl_qpos], cur[self._sl_qpos])
            np.subtract(v, cur[self._sl_qvel], out=v)
            np.abs(v, out=v)
            jump = float(v.max()) > 1e-6
        prev[:] = cur
        return b"".join(parts), t, jump

    def reset(self, n_steps: int, reason: str) -> tuple[dict, float]:
        """The ``/sim/reset`` record of the state in ``cur`` as the state after ``n_steps`` steps, and its time [s]."""
        t = float(self.cur[self._sl_time][0])
        return {"step": n_steps, "time": t, "reason": reason, "sig": self.full_sig,
                "state_b64": base64.b64encode(self.cur.astype("<f8").tobytes()).decode("ascii")}, t
