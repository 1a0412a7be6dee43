"""Instance grasping: fetch the object a goal image shows."""
