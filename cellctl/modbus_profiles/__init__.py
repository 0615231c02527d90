"""Modbus register maps shared by the Modbus driver and the Modbus cutter simulator (pure)."""

from cellctl.modbus_profiles.regmap import (
    BLOCK_KINDS,
    ControllerStatus,
    Field,
    MotionBlock,
    RegisterMap,
    decode_block,
    decode_status,
    decode_value,
    encode_block,
    encode_status,
    encode_value,
    load_regmap,
    quantize,
    regmap_from_dict,
)

__all__ = ["BLOCK_KINDS", "ControllerStatus", "Field", "MotionBlock", "RegisterMap", "decode_block",
           "decode_status", "decode_value", "encode_block", "encode_status", "encode_value", "load_regmap",
           "quantize", "regmap_from_dict"]
