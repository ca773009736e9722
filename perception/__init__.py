"""stereotrack.perception"""
