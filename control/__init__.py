"""stereotrack.control"""
