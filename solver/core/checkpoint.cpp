// Checkpoint and resume: the dynamic state in one list for both directions (archiveState), the
// stores' part from their column lists. Reads (save) / writes (load) every store, list, contact
// history and counter; load then derives what is not saved (rotation matrices, motion classes,
// pair constants, owners). Pre (load): a world set up as the saved one.
#include "solver/simulation.hpp"

#include <string>

namespace pelletdem::solver {


// ---- checkpoint and resume -------------------------------------------------------------------

namespace {
constexpr std::uint32_t kStateVersion = 2;  // 2: pair image shifts (periodic worlds)
}  // namespace

// The dynamic state, in one list for both directions (Archive: StateWriter with a const
// Simulation, StateReader with a mutable one), so that save and load cannot drift apart.
template <class Archive, class Self>
void Simulation::archiveState(Archive& a, Self& self) {
  a.section("spheres");
  // (the stores' column lists: every saved column, in their order)
  SphereStore::forEachColumn(self.spheres_, [&a](const char* name, auto& column) {
    a.values(std::string("spheres.") + name, column);
  });
  a.section("bodies");
  BodyStore::forEachColumn(self.bodies_, [&a](const char* name, auto& column, BodyStore::Column kind) {
    if (kind != BodyStore::Column::Derived) a.values(std::string("bodies.") + name, column);
  });
  a.section("bonds");
  a.values("bonds.a", self.bonds_.a);
  a.values("bonds.b", self.bonds_.b);
  a.values("bonds.restLength", self.bonds_.restLength);
  a.values("bonds.type", self.bonds_.type);
  a.values("bonds.types", self.bonds_.types);
  a.values("bonds.normalForce", self.bonds_.normalForce);
  a.values("bonds.shearForce", self.bonds_.shearForce);
  a.values("bonds.twistMoment", self.bonds_.twistMoment);
  a.values("bonds.bendMoment", self.bonds_.bendMoment);
  a.values("bonds.broken", self.bonds_.broken);
  a.section("walls");
  for (auto& w : self.walls_) {
    a.value("wall.motion", w.motion);
    a.values("wall.worldVertices", w.worldVertices);
    a.value("wall.rotation", w.rotation);
    a.value("wall.translation", w.translation);
    a.value("wall.angularVelocity", w.angularVelocity);
    a.value("wall.velocity", w.velocity);
    a.values("wall.verticesAtRebuild", w.verticesAtRebuild);
  }
  a.section("clock");
  a.value("time", self.time_);
  a.value("stepCount", self.stepCount_);
  a.value("nextPellet", self.nextPellet_);
  a.value("brokenBonds", self.brokenBonds_);
  a.value("removedBodies", self.removedBodies_);
  a.value("rebuilds", self.rebuilds_);
  a.value("prepared", self.prepared_);
  a.value("historyDt", self.historyDt_);
  a.value("forceRebuild", self.forceRebuild_);
  a.value("skin", self.skin_);
  a.value("maxRadius", self.maxRadius_);
  a.section("neighbours");
  a.value("grid", self.grid_);
  a.value("gridOrigin", self.gridOrigin_);
  a.values("sphereCell", self.sphereCell_);
  a.values("positionAtRebuild", self.positionAtRebuild_);
  a.values("pairStart", self.pairStart_);
  a.values("pairJ", self.pairJ_);
  a.values("pairShift", self.pairShift_);
  a.values("pairSpring", self.pairSpring_);
  a.values("pairActive", self.pairActive_);
  // (per-pair outputs: meaningful only for an active cross pair, written in the force pass that
  // reads them; the others hold whatever the slot last held)
  a.scratchValues("pairForce", self.pairForce_);
  a.scratchValues("pairTorqueI", self.pairTorqueI_);
  a.scratchValues("pairTorqueJ", self.pairTorqueJ_);
  a.values("pairFn", self.pairFn_);
  a.values("pairFt2", self.pairFt2_);
  a.values("revStart", self.revStart_);
  a.values("revPair", self.revPair_);
  a.section("wall contacts");
  a.values("wallCandStart", self.wallCandStart_);
  a.values("wallCand", self.wallCand_);
  a.values("wallSlotStart", self.wallSlotStart_);
  a.values("wallSlots", self.wallSlots_);
  a.values("wallSlotsPrev", self.wallSlotsPrev_);
  a.values("wallCount", self.wallCount_);
  a.values("wallCountPrev", self.wallCountPrev_);
  a.section("bond incidence");
  a.value("bondIncidenceDirty", self.bondIncidenceDirty_);
  a.values("sphereBondStart", self.sphereBondStart_);
  a.values("sphereBonds", self.sphereBonds_);
  a.values("bondGroupStart", self.bondGroupStart_);
  a.values("bondGroupSpheres", self.bondGroupSpheres_);
  a.values("bondSphereForce", self.bondSphereForce_);
  a.values("bondSphereTorque", self.bondSphereTorque_);
  a.section("end");
}

std::vector<StateDigest::Item> Simulation::stateDigest() const {
  StateDigest d;
  archiveState(d, *this);
  return d.items();
}

void Simulation::saveState(StateWriter& out) const {
  out.section("simulation");
  out.value(kStateVersion);
  // what the loading world must share (its set-up), checked on load
  out.value(config_.timeStep);
  out.value(static_cast<std::uint64_t>(materials_.size()));
  out.value(static_cast<std::uint64_t>(templates_.size()));
  out.value(static_cast<std::uint64_t>(walls_.size()));
  for (const Wall& w : walls_) {
    out.value(static_cast<std::uint64_t>(w.mesh.vertices.size()));
    out.value(static_cast<std::uint64_t>(w.mesh.triangles.size()));
  }
  archiveState(out, *this);
}


void Simulation::loadState(StateReader& in) {
  in.section("simulation");
  in.expect(kStateVersion, "state version");
  in.expect(config_.timeStep, "time step");
  in.expect(static_cast<std::uint64_t>(materials_.size()), "material count");
  in.expect(static_cast<std::uint64_t>(templates_.size()), "clump template count");
  in.expect(static_cast<std::uint64_t>(walls_.size()), "wall count");
  for (const Wall& w : walls_) {
    in.expect(static_cast<std::uint64_t>(w.mesh.vertices.size()), "wall vertex count");
    in.expect(static_cast<std::uint64_t>(w.mesh.triangles.size()), "wall triangle count");
  }
  archiveState(in, *this);
  for (const Wall& w : walls_)
    if (w.worldVertices.size() != w.mesh.vertices.size() || w.verticesAtRebuild.size() != w.mesh.vertices.size())
      throw CheckpointError("checkpoint does not match this run: wall '" + w.name + "' vertices");
  for (Wall& w : walls_) refreshWorldPlanes(w);
  ++wallsVersion_;
  const std::size_t ns = spheres_.size(), nb = bodies_.size();
  // (positionAtRebuild_ may be shorter: spheres added since the last rebuild force the next one)
  if (spheres_.velocity.size() != ns || spheres_.body.size() != ns || spheres_.radius.size() != ns ||
      spheres_.localOffset.size() != ns || bodies_.mass.size() != nb || bodies_.firstSphere.size() != nb ||
      bodies_.sphereCount.size() != nb || bodies_.orientation.size() != nb)
    throw CheckpointError("checkpoint is inconsistent (array sizes)");
  // the rotation matrices follow from the orientations, as the drift computes them
  bodies_.rotation.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) bodies_.rotation[b] = bodies_.orientation[b].toRotationMatrix();
  bodies_.inverseInertia.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) bodies_.inverseInertia[b] = bodies_.principalInertia[b].cwiseInverse();
  for (std::size_t b = 0; b < nb; ++b)
    if (bodies_.firstSphere[b] + static_cast<std::size_t>(bodies_.sphereCount[b]) > ns)
      throw CheckpointError("checkpoint is inconsistent (body spheres)");
  bodies_.motion.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) bodies_.motion[b] = classifyMotion(static_cast<BodyIndex>(b));
  for (MaterialId m : spheres_.material)
    if (m >= materials_.size()) throw CheckpointError("checkpoint names a material this run does not have");
  findPairMaterial();
  pairShapes_ = PairShapes::None;
  for (std::size_t i = 0; i < ns; ++i)
    notePairShape(spheres_.radius[i], bodies_.mass[spheres_.body[i]], minInertia(spheres_.body[i]));
  // the pairs' constants follow from the lists and the spheres (not saved)
  // (the lists may be shorter than the spheres: those added since the last rebuild force the next)
  if (pairStart_.size() > ns + 1 || (!pairStart_.empty() && pairStart_.back() != pairJ_.size()))
    throw CheckpointError("checkpoint is inconsistent (neighbour lists)");
  pairConst_.assign(pairConstantsUniform() ? 0 : pairJ_.size(), PairConstants{});
  for (std::size_t i = 0; i + 1 < pairStart_.size(); ++i)
    for (std::uint32_t k = pairStart_[i]; k < pairStart_[i + 1]; ++k)
      if (pairJ_[k] >= ns) throw CheckpointError("checkpoint is inconsistent (neighbour lists)");
      else if (!pairConstantsUniform()) pairConst_[k] = pairConstants(static_cast<std::uint32_t>(i), pairJ_[k]);
  fillOwners(pairStart_, pairJ_.size(), pairOwner_);
  if (!pairShift_.empty() && pairShift_.size() != pairJ_.size())
    throw CheckpointError("checkpoint is inconsistent (neighbour list shifts)");
  markShiftedPairs();
  if (wallCandStart_.empty() ? !wallCand_.empty() : wallCandStart_.back() != wallCand_.size())
    throw CheckpointError("checkpoint is inconsistent (wall candidate lists)");
  fillOwners(wallCandStart_, wallCand_.size(), wallCandOwner_);
  wallTorques_.resize(wallSlots_.size());  // (each force pass writes them before it reads them)
  // The triangle bins are a function of the walls' geometry and the grid: built again at the next
  // rebuild, as they were built in the saved run. The sphere bins are rebuilt at every rebuild.
  staticBinsDirty_ = true;
  threadPairsTeam_ = 0;  // the threads' cross pairs follow from the loaded lists
  escapeFlag_.store(false);
  if (prepared_) finalizeTables();  // no first force pass: the saved forces are the next kick's
}

}  // namespace pelletdem::solver
