"""Quaternions, rotations and the pinhole + radial-tangential camera, with Jacobians."""
