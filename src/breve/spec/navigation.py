"""Navigation in the spec (``navigation``): the sensors a mission carries and its estimators' start.

With ``navigation.enabled`` false (the default) nothing is drawn, nothing is logged and the spec
dumps (and hashes) as before the section existed. With it on, the filters of
:mod:`breve.navigation` fly along the mission on the sensors below and log their estimates'
errors against the truth; with ``navigation.control`` the controller and guidance act on the
estimate.

The defaults are the presets of :mod:`breve.navigation.sensors` (HG4930 gyro, BCT NST star
tracker, 18-bit encoders, a close-range lidar), where each number's source is given.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, field_validator

from breve.spec.schema_base import NonNegFloat, PositiveFloat, StrictModel, Vec3, nonzero_vector


class GyroSpec(StrictModel):
    angle_random_walk: NonNegFloat = Field(0.04, description="angle random walk [deg/sqrt(h)] (HG4930: 0.04)")
    bias_instability: NonNegFloat = Field(
        0.25, description="bias instability [deg/h] (HG4930: 0.25), flown as a rate random walk that moves the "
        "bias this much over bias_time")
    bias_time: PositiveFloat = Field(1000.0, description="the time over which the bias wanders by its instability [s]")
    initial_bias: NonNegFloat = Field(10.0, description="1-sigma per axis of the bias at the start [deg/h] (drawn; "
                                      "the filter starts from zero with this sigma)")


class StarTrackerSpec(StrictModel):
    period: PositiveFloat = Field(1.0, description="time between samples [s], rounded to whole control periods")
    latency: NonNegFloat = Field(
        0.1, description="time from a sample to its arrival at the filter [s], rounded to whole control periods; "
        "the filter fuses it at the time it was taken (0.1: the data lag Peleng's star tracker attitude system "
        "lists as its maximum, 100 ms)")
    cross_boresight: NonNegFloat = Field(6.0, description="1-sigma noise across the boresight [arcsec] (BCT NST: 6)")
    about_boresight: NonNegFloat = Field(40.0, description="1-sigma noise about the boresight [arcsec] (BCT NST: 40)")
    boresight: Vec3 = Field([0.0, 0.0, 1.0], description="boresight in the bus frame (normalised)")
    outages: list[Annotated[list[NonNegFloat], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list, description="[start, end] windows without a sample [s] (Sun or Earth in the field)")

    @field_validator("boresight")
    @classmethod
    def _nonzero(cls, v):
        return nonzero_vector(v, "the boresight")

    @field_validator("outages")
    @classmethod
    def _ordered(cls, v):
        for a, b in v:
            if not b > a:
                raise ValueError(f"an outage [start, end] needs end > start, got [{a}, {b}]")
        return v


class EncoderSpec(StrictModel):
    bits: Annotated[int, Field(ge=4, le=32)] = Field(18, description="counts per turn as a power of two")
    gear_ratio: PositiveFloat = Field(
        100.0, description="motor turns per joint turn: the joint rates are the motor-side encoder's counts "
        "(bits, on the motor) differenced over a control period (UR-class harmonic drives: about 100)")


class RelativeSensorSpec(StrictModel):
    period: PositiveFloat = Field(1.0, description="time between samples [s], rounded to whole control periods")
    latency: NonNegFloat = Field(
        0.2, description="time from a sample to its arrival at the filter [s], rounded to whole control periods; "
        "the filter fuses it at the time it was taken (0.2: assumed, one frame's pose solution on a flight "
        "processor; no datasheet)")
    sigma_0: NonNegFloat = Field(0.01, description="1-sigma per axis at zero range [m]")
    sigma_per_m: NonNegFloat = Field(1e-3, description="added 1-sigma per metre of range [m/m]")
    dropout: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = Field(
        0.02, description="probability that a sample is lost")
    accel_psd: PositiveFloat = Field(
        1e-8, description="the filter's unmodelled acceleration, white spectral density per axis [m^2/s^3]")


class NavigationSensorsSpec(StrictModel):
    gyro: GyroSpec = GyroSpec()
    star_tracker: StarTrackerSpec = StarTrackerSpec()
    encoders: EncoderSpec = EncoderSpec()
    relative: RelativeSensorSpec = RelativeSensorSpec()


class NavigationSpec(StrictModel):
    enabled: bool = Field(False, description="fly the navigation filters along the mission (nothing is drawn when false)")
    control: bool = Field(
        False, description="the controller and guidance act on the estimate (bus attitude and rate from the MEKF "
        "and the gyro, joint angles and rates from the encoders, the CoM from the relative filter; "
        "uncertainty.state_* do not apply then); false: the filters ride along, the controller reads the truth")
    sensors: NavigationSensorsSpec = NavigationSensorsSpec()
    initial_attitude: PositiveFloat = Field(0.1, description="1-sigma per axis of the attitude estimate's start [deg]")
    initial_position: PositiveFloat = Field(0.05, description="1-sigma per axis of the CoM position estimate's start [m]")
    initial_velocity: PositiveFloat = Field(0.005, description="1-sigma per axis of the CoM velocity estimate's start [m/s]")
    keep_out_sigmas: NonNegFloat = Field(
        3.0, description="with navigation.control: the keep-out the estimate must keep is keep_out.distance plus "
        "this many of the CoM estimate's position sigma (its largest axis), gated on the robot's distance in "
        "the estimated configuration; the scorecard's keep_out_min stays the true distance")
    attitude_error_limit: PositiveFloat = Field(
        0.02, description="gate: the attitude estimate's error, 99th percentile, under this [deg] (the reference "
        "mission: 0.0074)")
    position_error_limit: PositiveFloat = Field(
        0.05, description="gate: the CoM position estimate's error, 99th percentile, under this [m] (the reference "
        "mission: 0.013)")
