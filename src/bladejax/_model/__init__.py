"""The model layer: contact and breathing laws, the disk and the crack, the blade beam, the crack's
compliance, the assembled equations of motion (MODEL.md).
"""
