"""A simulated battery (SITL BATT_MONITOR=4, SIM_BATT_VOLTAGE 12.6 V), slowly draining.

Current follows the motor thrust (about 1 A for the electronics plus 5 A per unit of
summed motor thrust demand, so an Iris hovering at 4 x 0.53 draws about 11.5 A); the consumed charge lowers the
open-circuit voltage linearly from SIM_BATT_VOLTAGE to 85 % of it at BATT_CAPACITY, and the load sags
it through 20 mOhm of internal resistance. Only BATT_LOW_VOLT / BATT_CRT_VOLT matter to the
failsafe, and both actions default to warn-only.
"""

from __future__ import annotations

from autopilot_bridge.parameters import ParameterStore

IDLE_CURRENT_A = 1.0
CURRENT_PER_THRUST_A = 5.0
INTERNAL_RESISTANCE_OHM = 0.02
EMPTY_FRACTION = 0.85


class Battery:
    def __init__(self, params: ParameterStore) -> None:
        self._params = params
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.voltage_v = float(params["SIM_BATT_VOLTAGE"])

    def reset(self) -> None:
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.voltage_v = float(self._params["SIM_BATT_VOLTAGE"])

    def update(self, thrust_sum: float, armed: bool, dt: float) -> None:
        """``thrust_sum`` = the four motors' thrust demands (0..4)."""
        self.current_a = IDLE_CURRENT_A + (CURRENT_PER_THRUST_A * thrust_sum if armed else 0.0)
        self.consumed_mah += self.current_a * dt / 3.6
        full = float(self._params["SIM_BATT_VOLTAGE"])
        cap = float(self._params["BATT_CAPACITY"])
        frac = min(self.consumed_mah / cap, 1.0) if cap > 0.0 else 0.0
        ocv = full * (1.0 - (1.0 - EMPTY_FRACTION) * frac)
        self.voltage_v = max(0.0, ocv - INTERNAL_RESISTANCE_OHM * self.current_a)

    @property
    def remaining_pct(self) -> int:
        """0..100, or -1 when BATT_CAPACITY is 0 (unknown), as BATTERY_STATUS expects."""
        cap = float(self._params["BATT_CAPACITY"])
        if cap <= 0.0:
            return -1
        return int(max(0.0, min(100.0, 100.0 * (1.0 - self.consumed_mah / cap))))
