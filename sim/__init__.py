"""stereotrack.sim"""
