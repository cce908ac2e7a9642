#pragma once
/// The DEM world and its step loop. Pipeline of stages (STYLE.md practice 3):
///   integrate (first half kick + drift) -> walls to t+dt -> broad phase (cell grid + Verlet
///   list with skin, rebuilt on displacement) -> narrow phase + contact forces (pairs, walls,
///   bonds; each writes only its own per-contact slots) -> gather per sphere (fixed order, no
///   atomics: results do not depend on the thread count) -> reduce per body -> second half kick.
/// Particles and bodies are structures of arrays; contact history lives in flat arrays aligned
/// with the Verlet list and is carried over at every rebuild.
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "solver/bonds/bonds.hpp"
#include "solver/core/stores.hpp"
#include "solver/neighbour/cell_grid.hpp"
#include "solver/clump_template.hpp"
#include "solver/contact/laws/hertz_tsuji/hertz_mindlin.hpp"
#include "solver/materials.hpp"
#include "solver/walls/mesh.hpp"
#include "solver/walls/wall.hpp"
#include "solver/observer.hpp"
#include "solver/neighbour/pair_search_kernel.hpp"
#include "solver/parallel/spin_barrier.hpp"
#include "solver/core/state_archive.hpp"
#include "solver/parallel/team_trials.hpp"
#include "solver/vec.hpp"

namespace pelletdem::solver {

struct PairContactBatch;
struct WallContactBatch;
struct SymmetricTopBatch;

struct SimulationConfig {
  double timeStep = 1.73e-5;               ///< s
  Vec3 gravity = Vec3(0, 0, -9.81);        ///< m/s^2
  Vec3 domainMin = Vec3::Constant(-1.0);   ///< m, bodies leaving this box escape
  Vec3 domainMax = Vec3::Constant(1.0);    ///< m
  double skin = 0;                         ///< Verlet skin, m; 0 = skinPerRadius x the largest radius
  /// The skin in largest sphere radii where `skin` is 0. A wider skin rebuilds less often and
  /// scans more candidates every step: 0.5 suits slow, dense packings (the can, the drums), a
  /// chute's falling stream rebuilds every ~40 steps at 0.5 and runs a little faster at 0.6.
  double skinPerRadius = 0.5;
  int threads = 1;                         ///< OpenMP threads of the force pass
  /// When set, each step takes its thread count from here (>= 1; a service lends idle cores to
  /// a running run). Results do not depend on the thread count, so it may change mid-run.
  const std::atomic<int>* threadBudget = nullptr;
  /// A step uses no more than one thread per this many spheres: below, what the threads share
  /// costs more than the work they split (a spin barrier takes ~0.4 us on this project's
  /// machine, two a step; a step of 128 spheres ~9 us on one thread). Between this floor and
  /// kTeamTrialSpheresPerThread the team trials below decide at run time: whether drum-179 (179
  /// spheres) runs faster on 2 threads or on 1 depends on the host and its minute, so no fixed
  /// limit suits every host.
  /// Results do not depend on it; tests lower it to run small worlds on several threads.
  std::size_t minSpheresPerThread = 64;
  /// A small world that may run on several threads (under kTeamTrialSpheresPerThread spheres a
  /// thread) times its batched steps now and then on the full team and on one thread, and runs
  /// on the faster until the next trial: what the threads share costs a different amount on
  /// every machine and every minute (the 546-sphere can runs faster on 2 threads than on 1 on
  /// some hosts, slower on a host whose one core runs 1.2x slower than the other). Results do
  /// not depend on it (the thread count never changes a result); off: always the full team.
  bool trialTeams = true;
  /// A body that leaves the domain (escapeMin/escapeMax): Fail stops the run with an error;
  /// Remove takes it out at the next neighbour-list rebuild (it flies on, outside, until then: a
  /// removal renumbers the spheres and rebuilds the lists, and a chute loses pellets at its belt's
  /// end every few steps, which had made most of its rebuilds). A non-finite state always fails.
  enum class EscapePolicy { Fail, Remove } escape = EscapePolicy::Fail;
  /// Periodic directions (x, y, z): along them the domain's extent is the period, a pellet that
  /// leaves one side comes back through the other and contacts act across the boundary
  /// (minimum image). Contract: the extent is at least 3 cells (3 x (largest diameter + skin));
  /// walls must repeat with the period - in practice span the domain along it, with a margin of
  /// a pellet length past both sides (pellets are wrapped back into the domain at each
  /// neighbour-list rebuild, so in between, and by their own extent, they stick out a little).
  std::array<bool, 3> periodic{false, false, false};
  /// Every this many neighbour-list rebuilds, the bodies are renumbered in the spatial order of
  /// their cells (one-cell layers across gravity's axis, Morton order in each), a pellet's bodies
  /// staying together, so that contact neighbours lie close in memory (LIGGGHTS' atom sort);
  /// 0: never. Body and sphere indices change then (pellet ids do not), as after removeBodies:
  /// only for callers that track pellets by id.
  std::uint32_t reorderEveryRebuilds = 0;
  /// Whether a point sphere's orientation (one isotropic sphere at its body's centre of mass:
  /// drum spheres, equivalent spheres, the spheres of bonded pellets) is integrated. No force,
  /// torque or sphere position depends on it: it is only reported (particle snapshots), so a run
  /// that writes none leaves it at its initial value and spares ~10-15 % of a sphere drum's step
  /// (LIGGGHTS' spheres have no orientation at all). Multi-sphere bodies always turn.
  bool pointSphereOrientations = true;
};
/// The reorder interval the scenarios and the bench cases use (a reorder costs about a rebuild;
/// LIGGGHTS sorts its atoms every 1000 steps by default).
inline constexpr std::uint32_t kReorderEveryRebuilds = 10;

static_assert(sizeof(BondType) == 16 * sizeof(double), "BondType has padding: its digest would hash undefined bytes");
template <>
struct DigestedAsBytes<BondType> : std::true_type {};
template <>
struct ArchivedAsBytes<GridGeometry> : std::true_type {};

/// Time-step check (PHYSICS.md section 7; docs/physics.md "Time step"). Each limit is linear in
/// dt, so `stableTimeStep` is the largest step that meets all three.
struct TimeStepReport {
  double rayleighTime = 0;        ///< s, of the smallest sphere at its body's density
  double fractionOfRayleigh = 0;  ///< dt / T_R (want <= 0.4)
  double hertzContactTime = 0;    ///< s, the shortest damped contact at `impactSpeed` (pair or wall)
  double stepsPerContact = 0;     ///< want >= 20
  /// c_n dt / m* at the deepest overlap of an impact at `impactSpeed`, for the smallest sphere
  /// (want <= 0.5: a body pressed between two such contacts loses at most its approach speed
  /// to their damping within one step; above it the explicit kick overshoots and adds energy)
  double dampingPerStep = 0;
  double stableTimeStep = 0;      ///< s, the largest dt meeting the three limits
  std::vector<std::string> warnings;
};
inline constexpr double kMaxFractionOfRayleigh = 0.4;
inline constexpr double kMinStepsPerContact = 20;
inline constexpr double kMaxDampingPerStep = 0.5;
double rayleighTime(double radius, double density, double youngs, double poisson);

struct RunResult {
  bool cancelled = false;
  std::uint64_t steps = 0;
};

class Simulation {
 public:
  explicit Simulation(SimulationConfig config);

  // ---- set-up (SceneBuilder-style) ----
  MaterialTable& materials() { return materials_; }
  [[nodiscard]] const MaterialTable& materials() const { return materials_; }
  TemplateId addClumpTemplate(ClumpTemplate t);
  [[nodiscard]] const ClumpTemplate& clumpTemplate(TemplateId id) const { return templates_.at(id); }

  /// A free sphere; returns its body. `pellet` < 0: a new pellet id.
  BodyIndex addSphere(const Vec3& position, double radius, MaterialId material,
                      const Vec3& velocity = Vec3::Zero(), const Vec3& omega = Vec3::Zero(),
                      long pellet = -1);
  /// A sphere with a given mass and isotropic inertia (a sphere of a bonded pellet).
  BodyIndex addSphereWithMass(const Vec3& position, double radius, double mass, MaterialId material,
                              const Vec3& velocity, const Vec3& omega, std::uint32_t pellet);
  /// A rigid clump instance: its centre of mass at `position`, `orientation` maps the template's
  /// input frame to the world.
  BodyIndex addClump(TemplateId t, const Vec3& position, const Quat& orientation,
                     MaterialId material, const Vec3& velocity = Vec3::Zero(),
                     const Vec3& omega = Vec3::Zero());
  /// A bonded pellet: the template's spheres as separate bodies sharing the union mass in
  /// proportion to their volumes, bonded wherever two spheres touch or overlap. Returns the
  /// pellet id.
  std::uint32_t addBondedPellet(TemplateId t, const Vec3& position, const Quat& orientation,
                                MaterialId material, const BondParams& bond,
                                const Vec3& velocity = Vec3::Zero(), const Vec3& omega = Vec3::Zero());
  WallId addWall(std::string name, TriangleMesh mesh, MaterialId material, WallMotion motion = {});
  /// Changes a wall's prescribed motion from now on (e.g. start the rotation after settling,
  /// open a door). The motion's clock is the simulation time.
  void setWallMotion(WallId w, const WallMotion& motion);
  /// Removes bodies (their spheres, bonds and contact history). Pellet ids of the remaining
  /// bodies are unchanged.
  void removeBodies(std::vector<BodyIndex> bodies);
  /// Removes the bodies outside the domain now (policy Remove does it at each rebuild; call
  /// this before counting the bodies at the end of a run). Returns whether any was removed.
  bool removeEscapedBodies();

  // ---- running ----
  /// Advances one time step.
  void step();
  /// Advances `n` time steps (as n calls of step(), to the bit; faster where no step hook is set:
  /// the steps between two neighbour-list rebuilds share one parallel region).
  void advance(std::uint64_t n);
  /// Runs until `endTime` (s), calling `observer->onSample` every `sampleInterval` (s) of simulated
  /// time counted from `sampleOrigin` (s; NaN: the call's start time), i.e. at origin + k x
  /// interval (a run resumed from a checkpoint keeps the clock of the run it continues).
  /// Returns early (cancelled) when `*cancel` becomes true (checked every step).
  RunResult run(double endTime, double sampleInterval, StepObserver* observer = nullptr,
                const std::atomic<bool>* cancel = nullptr,
                double sampleOrigin = std::numeric_limits<double>::quiet_NaN());

  // ---- checkpoint and resume ----
  /// Writes the whole dynamic state: spheres, bodies, bonds, the Verlet lists with their contact
  /// history, the wall contacts, every wall's motion and pose, time, step count and counters.
  /// Loaded into a Simulation set up the same way (same materials, templates and walls, in the
  /// same order), the run continues bit for bit as the saved one would have.
  void saveState(StateWriter& out) const;
  /// The state item by item as saveState archives it, each with a hash of its bytes: two runs
  /// with the same digest have the same state to the bit (tests/solver/golden_test.cpp).
  [[nodiscard]] std::vector<StateDigest::Item> stateDigest() const;
  /// Replaces the dynamic state with a saved one. Throws CheckpointError when the set-up
  /// differs (materials, templates, walls, time step) or the bytes are not a saved state.
  void loadState(StateReader& in);
  /// Called after every step (used by scenarios for insertion, door opening, removal). A run
  /// with one goes step by step.
  void setStepHook(std::function<void(Simulation&)> hook) { stepHook_ = std::move(hook); }
  /// A hook that acts at times of its own: called after every step whose time reaches its due
  /// time less half a step (the first due time: `firstDue`, s); it returns its next due time
  /// (+infinity: never again). Between due times the run goes on in batches. Contract: called
  /// at any other step, it would do nothing (so the run is that of a step hook, to the bit).
  /// Not saved with the state: set it again after loadState.
  void setTimedHook(std::function<double(Simulation&)> hook, double firstDue) {
    timedHook_ = std::move(hook);
    hookDue_ = firstDue;
  }

  // ---- state ----
  [[nodiscard]] double time() const { return time_; }
  [[nodiscard]] std::uint64_t stepCount() const { return stepCount_; }
  [[nodiscard]] const SimulationConfig& config() const { return config_; }
  [[nodiscard]] const SphereStore& spheres() const { return spheres_; }
  [[nodiscard]] const BodyStore& bodies() const { return bodies_; }
  [[nodiscard]] const BondStore& bonds() const { return bonds_; }
  [[nodiscard]] const std::vector<Wall>& walls() const { return walls_; }
  [[nodiscard]] std::uint32_t pelletCount() const { return nextPellet_; }
  [[nodiscard]] std::size_t brokenBonds() const { return brokenBonds_; }
  [[nodiscard]] std::uint64_t removedBodies() const { return removedBodies_; }
  [[nodiscard]] std::uint64_t neighborRebuilds() const { return rebuilds_; }
  /// OpenMP threads the next step's loops ask for (the configured count, limited by the world's
  /// size: SimulationConfig::minSpheresPerThread).
  [[nodiscard]] int threadsPerStep() const { return teamSize(); }
  /// A team trial (SimulationConfig::trialTeams) is under way: the next batch runs one of its
  /// rounds. Diagnostic: results do not depend on it.
  [[nodiscard]] bool teamTrialUnderWay() const { return teamTrialApplies(fullTeam()) && teamTrials_.trying(); }
  /// The threads' shares of the spheres as ascending fractions (0 ... 1; one more than the
  /// threads), as the load balance last moved them; empty while they are even. Diagnostic:
  /// results do not depend on them.
  [[nodiscard]] const std::vector<double>& threadShares() const { return threadSplit_; }
  [[nodiscard]] double skin() const { return skin_; }
  /// The wall lists' skin, m: kWallSkinPerSkin x skin(). A pair's list entry must allow both
  /// spheres' moves (half the skin each), a wall's only the sphere's (and the wall's): with twice
  /// the skin a sphere may move four times as far before a wall forces a rebuild, and a far
  /// wall candidate costs one plane test a step. (A stream that moves as a whole then rebuilds
  /// when its spread reaches the skin, not when its fastest sphere passes half of it.)
  static constexpr double kWallSkinPerSkin = 2.0;
  [[nodiscard]] double wallSkin() const { return kWallSkinPerSkin * skin_; }

  /// Sphere-sphere contacts currently touching: calls f(i, j, normalForce, tangentialForceNorm).
  template <class F>
  void forEachPairContact(F&& f) const {
    for (std::size_t i = 0; i + 1 < pairStart_.size(); ++i)
      for (std::uint32_t k = pairStart_[i]; k < pairStart_[i + 1]; ++k)
        if (pairActive_[k]) f(static_cast<SphereIndex>(i), pairJ_[k], pairFn_[k], std::sqrt(pairFt2_[k]));
  }
  /// Sphere-sphere contacts currently touching with the tangential force on i as a vector:
  /// calls f(i, j, normalForce, tangentialForce). Pre: contactVectorsCurrent().
  template <class F>
  void forEachPairContactVector(F&& f) const {
    for (std::size_t i = 0; i + 1 < pairStart_.size(); ++i)
      for (std::uint32_t k = pairStart_[i]; k < pairStart_[i + 1]; ++k)
        if (pairActive_[k]) f(static_cast<SphereIndex>(i), pairJ_[k], pairFn_[k], pairFtVector_[k]);
  }
  /// Whether the pair contacts' tangential force vectors are those of the last step: they are
  /// kept only in steps that record them (a step that reaches a sample of run(), or every step
  /// while setRecordContactVectors(true)), not in the hot loop of every step.
  [[nodiscard]] bool contactVectorsCurrent() const { return vectorsStep_ == stepCount_ && stepCount_ > 0; }
  /// Keeps the pair contacts' tangential force vectors in every step from now on (tests; run()
  /// records the steps that reach its samples by itself).
  void setRecordContactVectors(bool on) { recordVectorsAlways_ = on; }
  /// Wall contacts of sphere i.
  [[nodiscard]] int wallContactCount(SphereIndex i) const {
    return i < wallCount_.size() ? wallCount_[i] : 0;  // spheres added since the last force pass have none
  }
  [[nodiscard]] const WallContact& wallContact(SphereIndex i, int k) const {
    return wallSlots_[wallSlotStart_[i] + static_cast<std::uint32_t>(k)];
  }
  /// Total force that the spheres exert on wall w now, N.
  [[nodiscard]] Vec3 forceOnWall(WallId w) const;
  [[nodiscard]] double kineticEnergy() const;        ///< J, translation + rotation
  [[nodiscard]] double potentialEnergy() const;      ///< J, gravity relative to z = 0 direction
  [[nodiscard]] double elasticEnergy() const;        ///< J, stored in Hertz normal overlaps
  [[nodiscard]] double maxSphereSpeed() const;
  [[nodiscard]] TimeStepReport checkTimeStep(double impactSpeed = 5.0) const;

  /// Sets a body's velocity and angular velocity (tests, insertion).
  void setBodyVelocity(BodyIndex b, const Vec3& v, const Vec3& omega);
  /// Moves a body rigidly (set-up only: contacts are rebuilt at the next step).
  void setBodyPose(BodyIndex b, const Vec3& position, const Quat& orientation);

 private:
  void prepare();                     // finalize tables, first force evaluation
  void finalizeTables();              // material tables and the interaction check
  // saveState / loadState's arrays and counters, one list for both directions
  template <class Archive, class Self>
  static void archiveState(Archive& a, Self& self);
  void updateWalls(double t);
  void updateSpheresFromBodies();
  bool needsRebuild() const;
  // The spheres' displacements since the last rebuild: the largest one's square and their
  // bounding box. (Untracked: `infinite`, a rebuild is due.)
  struct Displacements {
    double max2 = 0;
    Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity());
    Vec3 hi = Vec3::Constant(-std::numeric_limits<double>::infinity());
    __attribute__((always_inline)) void add(const Vec3& d) {
      max2 = std::max(max2, d.squaredNorm());
      lo = lo.cwiseMin(d);
      hi = hi.cwiseMax(d);
    }
    void merge(const Displacements& o) {
      max2 = std::max(max2, o.max2);
      lo = lo.cwiseMin(o.lo);
      hi = hi.cwiseMax(o.hi);
    }
    static Displacements infinite() {
      Displacements d;
      d.max2 = std::numeric_limits<double>::infinity();
      d.lo = -d.lo;
      d.hi = -d.hi;
      return d;
    }
  };
  // whether the neighbour lists must be rebuilt: forced; two spheres' relative displacement
  // possibly past the skin (bounded by the smaller of twice the largest displacement and the
  // diagonal of the displacements' box: a stream that moves as a whole gets the second); or a
  // sphere's plus a moving wall's past the wall skin (wallsMovedTooFar)
  // (`view`: a thread's walls in a batch, placeWallView; null: walls_)
  struct WallWork;
  [[nodiscard]] bool rebuildDue(const Displacements& d, const WallWork* view = nullptr) const;
  [[nodiscard]] bool wallsMovedTooFar(double maxSphereDisp, const WallWork* view = nullptr) const;
  void rebuildNeighbors(const std::vector<std::uint32_t>* newToOld);
  // the candidate pairs within reach, into foundPairs_ by fill bucket (bucketEnd: each bucket's
  // end sphere), on `team` threads
  void searchCandidatePairs(int team, const std::uint32_t* bucketEnd);
  // a cell shift's code (FoundPair::cellShift) as a vector, m
  [[nodiscard]] Vec3 cellShiftVector(std::uint8_t code) const;
  void binTriangles(const std::vector<WallId>& walls, bool restFrame, KeyedBins<TriangleRef>& bins) const;
  void computeForces();                // rebuild if needed + force pass without a kick
  // kick + drift + spheres; returns the displacements since the last rebuild (timed: for the
  // load balance)
  Displacements firstHalfStep(double dt, bool timed = false);
  // one parallel region: contacts, gather, reduce (+ kick); timed: for the load balance
  void forcePass(double halfDt, bool timed = false);
  // The force stages, each thread on its own range of bodies and their spheres (threadRange),
  // in two phases with one barrier between them (forcePass, the batch):
  //  1. a share of the cross pairs (i and j in different threads' ranges) into per-pair slots,
  //     its spheres' wall contacts, and (worksharing) the bonds;
  //  2. its spheres' pair sums added directly (cross pairs from the slots, in their place in
  //     the order), then the gather of walls and bonds, then its bodies' reduction.
  // Every sphere's sum takes its terms in one order (the pairs in which it is j, in pair order,
  // then its own, then walls, then bonds) whatever the thread count: results are bit-identical.
  struct ThreadRange {
    std::size_t lo, hi;    ///< bodies [lo, hi)
    std::size_t slo, shi;  ///< their spheres [slo, shi)
  };
  [[nodiscard]] ThreadRange threadRange(int me, int nt) const;
  // a thread's pairs that cross into other threads' ranges, valid until the next rebuild
  struct alignas(64) ThreadPairs {  // (own cache lines: each thread appends to its own lists)
    std::vector<std::uint32_t> outI, outK;  ///< pairs k (of sphere i) whose j is past the range
    std::vector<std::uint32_t> inS, inK;    ///< pairs k in which sphere s of the range is j, from
                                            ///< a sphere before the range (s, then k ascending)
  };
  void buildThreadPairs(ThreadPairs& tp, const ThreadRange& r) const;
  // sizes the lists for `team` threads; true when they must be built (a rebuild or another team)
  bool threadPairsStale(int team);
  void crossPairForces(int me, int nt);          // phase 1: share me of nt, into the slots
  void endPairContact(std::uint32_t k);          // pair k parted: inactive, no history
  void ownPairForces(const ThreadRange& r, const ThreadPairs& tp);  // phase 2: the sums
  // A candidate pair found touching by ownPairForces' first pass (or a cross pair's place in
  // the order: its j past the range, its force in the slots). Its distance is computed again when
  // it is gathered (the same operations): every candidate writes an entry, and 8 bytes instead
  // of the 48 with the distance took the scan's stores out of its way.
  struct TouchingPair {
    std::uint32_t i, k;  ///< sphere i and the pair's index in i's list
  };
  // The arrays the candidate test reads, as local pointers: through the members, every store
  // in the loop (a parted contact's end, the chunk's entries) made the compiler reload them.
  struct CandidateArrays {
    const std::uint32_t* pairJ;
    const Vec3* position;
    const double* radius;
    const std::uint8_t* active;
    const std::uint8_t* shifted;  ///< null unless periodic
    const Vec3* shift;            ///< null unless periodic
  };
  [[nodiscard]] CandidateArrays candidateArrays() const;
  // candidate k of sphere i (at xi, radius ri), written to `out` whatever the outcome (the caller
  // keeps it on a hit: no branch on the outcome); a contact that parted ends; true if it touches
  bool findTouching(const CandidateArrays& a, std::uint32_t i, const Vec3& xi, double ri, std::uint32_t k,
                    TouchingPair& out);
  // x_i - x_j of pair k (j's image nearest i), the one computation of the test and the gather
  static Vec3 pairSeparation(const CandidateArrays& a, const Vec3& xi, std::uint32_t j, std::uint32_t k);
  // touching pair c into lane l of a batch (evaluatePairContacts; its distance as findTouching
  // computed it); a lane's history and reported forces back into pair k
  // What the gather puts into a lane per contact; the rest is in every lane already
  struct PairLanes {
    bool params;     ///< the pair's material parameters
    bool constants;  ///< the pair's constants (pairConst_)
  };
  void gatherPairContact(PairContactBatch& b, int l, const TouchingPair& c, PairLanes perContact) const;
  // When every sphere has one material (checked at each rebuild), its pair parameters into every
  // lane of `b` once; when every pair's constants are the same (pairShapes_), those too; and
  // which of them the gather must still put per contact
  PairLanes pairLanesPerContact(PairContactBatch& b) const;
  void findPairMaterial();  // pairMaterial_ from the spheres
  void keepPairContact(const PairContactBatch& b, int l, std::uint32_t k);
  // One thread's wall-contact search (wallForces): the candidates within reach of their plane,
  // those touching, and the spheres given contacts (kept across steps: no allocation a step)
  struct alignas(64) WallWork {
    struct Touch {
      ClosestPoint cp;
      double d2;        ///< |x_i - cp|^2, m^2 (onPlane: h^2)
      double h;         ///< x_i's signed distance from the triangle's plane, m
      std::uint32_t k;  ///< the candidate (wallCand_)
      bool onPlane;     ///< a face contact: cp the foot of x_i on the plane, the plane's normal
    };
    std::vector<std::uint32_t> withinReach;
    std::vector<Touch> touching;
    std::vector<std::uint32_t> touched;  ///< spheres, ascending
    // every wall as this thread reads it in a step: thread 0 walls_ (updateWalls places them),
    // another thread walls_ for the fixed walls and its own copies of the moving ones
    std::vector<Wall> mirror;
    std::vector<const Wall*> view;
    std::uint64_t viewVersion = ~std::uint64_t{0};  ///< wallsVersion_ of the views
  };
  // this thread's views of the walls, placed at time t (copied afresh after a change of walls)
  void placeWallView(WallWork& work, int me, double t);
  std::uint64_t wallsVersion_ = 0;  // bumped by every change of walls_ but their motion in time
  std::vector<WallWork> wallWork_;  // one per thread
  void wallForces(std::size_t slo, std::size_t shi, WallWork& work);  // phase 2, into the slots
  void addWallContacts(const WallWork& work);  // phase 2: the slots into the touched spheres' sums
  void bondForces();  // worksharing (omp for nowait) over the bond groups
  // phase 1 (every thread's cross pairs, shared out evenly, and the bonds) and phase 2 (the
  // range's walls and own pairs, then its bodies) of thread me of nt (inside a parallel region,
  // a barrier between them); phase 2 returns kEscapedOutside | kNotFinite bits of its bodies
  // (0: none) (phase 1 needs every thread's cross pairs listed: buildThreadPairs, then a barrier)
  void forcePhase1(int me, int nt, bool haveBonds);
  std::uint8_t forcePhase2(const ThreadRange& r, const ThreadPairs& tp, WallWork& walls, double halfDt, bool refresh,
                           bool haveBonds);
  // one sphere's / body's share of the stages above (the batch of steps calls them on its
  // threads' own ranges)
  void gatherSphere(std::size_t i, bool haveBonds);  // its bonds' part (inline: most spheres have none)
  // kEscapedOutside: the body is outside the domain, kNotFinite: its state is not finite (0:
  // neither); refresh: the kicked angular velocity and sphere velocities too (refreshVelocities)
  static constexpr std::uint8_t kEscapedOutside = 1, kNotFinite = 2;
  std::uint8_t reduceBody(std::size_t b, double halfDt, bool refresh);
  // phase 2's last part: the range's bodies, each after its spheres' bond terms (gatherSphere),
  // reduced and kicked (four at a time where the lanes allow); returns their escape bits
  std::uint8_t reduceBodies(const ThreadRange& r, double halfDt, bool refresh, bool haveBonds);
  // those bits of a body at x moving at v (every component finite: Eigen's allFinite, in scalar tests)
  [[nodiscard]] std::uint8_t stateBits(const Vec3& x, const Vec3& v) const {
    if (!(std::isfinite(x.x()) && std::isfinite(x.y()) && std::isfinite(x.z()) && std::isfinite(v.x()) &&
          std::isfinite(v.y()) && std::isfinite(v.z())))
      return kNotFinite;
    return outsideDomain(x) ? kEscapedOutside : 0;
  }
  // whether escape bits stop the run now: a non-finite state, or any escape under Fail (under
  // Remove an escaped body waits for the next rebuild)
  [[nodiscard]] bool escapeStops(std::uint8_t bits) const {
    return (bits & kNotFinite) || (bits && config_.escape == SimulationConfig::EscapePolicy::Fail);
  }
  void refreshVelocities(std::size_t b);
  // first half kick and drift of bodies [lo, hi); the spheres' displacements since the last
  // rebuild into `moved` when `track`
  void kickAndDriftBodies(std::size_t lo, std::size_t hi, double dt, bool track, Displacements& moved);
  // the first body of thread t's range when nt threads split the bodies by sphere count (t = nt:
  // the end), the same split in step() and the batch: the balanced shares of the force phases
  // (threadSplit_; the batch's drift too), or (drift true) step()'s drift's own (driftSplit_:
  // its cost is the same for every sphere, but the two cores' speeds are not)
  [[nodiscard]] std::size_t threadBodyStart(int t, int nt, bool drift = false) const;
  [[nodiscard]] int symmetricTopAxis(BodyIndex b) const;  // its symmetry axis, -1 if none (or isotropic)
  // bodies [b, b + 4) below hi are four point spheres / four bodies of three spheres each, their
  // spheres consecutive (firstSphere ascends, each body's spheres contiguous): the four-body
  // paths across SIMD lanes (solver/integrate/body_drift_batch.hpp)
  [[nodiscard]] bool fourPointSpheresAt(std::size_t b, std::size_t hi) const;
  [[nodiscard]] bool fourThreeSphereBodiesAt(std::size_t b, std::size_t hi) const;
  // one isotropic sphere at its centre of mass (its orientation turns no force)
  // The arrays the per-body sweeps (kickAndDriftBodies, forcePhase2) read and write, as local
  // pointers: through the members, every store made the compiler reload them.
  struct BodyArrays {
    const std::uint8_t* motion;
    const std::uint32_t *firstSphere, *sphereCount;
    Vec3 *x, *v, *L, *w, *f, *t;  // bodies: position, velocity, angular momentum and velocity, totals
    const double* mass;
    const Vec3* invInertia;
    Vec3 *sphereX, *sphereV;
    const Vec3 *sphereF, *sphereT;
  };
  [[nodiscard]] BodyArrays bodyArrays();
  [[nodiscard]] bool isotropicMotion(BodyIndex b) const {  // a point sphere or another isotropic body
    return bodies_.motion[b] == BodyStore::kPointSphere || bodies_.motion[b] == BodyStore::kIsotropic;
  }
  [[nodiscard]] std::uint8_t classifyMotion(BodyIndex b) const;  // BodyStore::motion of body b
  // body b (a symmetric top about axis k) into lane n of the drift's batch (its spheres' rest
  // positions only when tracked)
  void putSymmetricTop(SymmetricTopBatch& batch, int n, BodyIndex b, int k, bool track) const;
  void turnSymmetricTop(BodyIndex b, double dt, int k);   // the drift's new orientation
  void placeSymmetricTop(BodyIndex b, int k);             // then its matrix, omega and spheres
  void countBrokenBonds();
  // Steps in one parallel region with spin barriers (no step hook; the displacement since the
  // last rebuild tracked) until `maxSteps`, `endTime`, the step that reaches `nextSample` or
  // the timed hook's due time (the caller then runs the hook), a cancel, an escape that stops
  // the run (escapeStops), or a step whose drift asks for a rebuild (finished outside the region).
  // Returns the steps taken (>= 1); each is the step() of the same state, to the bit.
  std::uint64_t advanceBatch(std::uint64_t maxSteps, double endTime, double nextSample,
                             const std::atomic<bool>* cancel);
  [[nodiscard]] bool canBatch() const {
    return !stepHook_ && !recordVectorsAlways_ && prepared_ && !forceRebuild_ && positionAtRebuild_.size() == spheres_.size();
  }
  void takeThreadBudget();  // the thread count of the next step from config_.threadBudget
  void rebuildOrReorder();  // a due rebuild, every reorderEveryRebuilds-th as a spatial reorder
  void driftBody(BodyIndex b, double dt);
  void updateBodySpheres(BodyIndex b, bool positions);
  void setSpheresFromRotation(BodyIndex b, const Mat3& r, bool positions);
  // throws the error of the first body in [lo, hi) whose state stops the run (escapeStops)
  void handleEscapes(std::size_t lo = 0, std::size_t hi = ~std::size_t{0});
  // renumbers bodies (kept ones in `order`, old indices) and their spheres, bonds and contact
  // history, then rebuilds the neighbour lists; removeBodies and the spatial reorder use it
  void applyBodyOrder(const std::vector<BodyIndex>& order);
  bool reorderBySpace();  // false: already in order (nothing done)
  [[nodiscard]] int slabAxis() const;  // the reorder's slab axis (reorderBySpace)
  [[nodiscard]] bool outsideDomain(const Vec3& x) const {
    return (x.array() < escapeMin_.array()).any() || (x.array() > escapeMax_.array()).any();
  }
  void wrapPeriodic();                                   // pellets back into the period
  /// The multiple of the period along each periodic axis that brings x into [min, max).
  [[nodiscard]] Vec3 periodicShift(const Vec3& x) const;
  [[nodiscard]] std::uint64_t cellKey(const Vec3& x) const;  // wrapped along periodic axes
  [[nodiscard]] bool pairExcluded(SphereIndex i, SphereIndex j) const;
  [[nodiscard]] double minInertia(BodyIndex b) const;
  /// Threads of the parallel loops: the configured count, but no more than one per
  /// config_.minSpheresPerThread spheres. Results do not depend on it.
  [[nodiscard]] int fullTeam() const {
    return static_cast<int>(std::clamp<std::size_t>(spheres_.size() / std::max<std::size_t>(config_.minSpheresPerThread, 1), 1,
                                                    static_cast<std::size_t>(std::max(config_.threads, 1))));
  }
  /// fullTeam, or the team a trial runs or chose (SimulationConfig::trialTeams; fixed within a
  /// batch: the trial moves on only between batches)
  [[nodiscard]] int teamSize() const {
    const int full = fullTeam();
    return teamTrialApplies(full) ? teamTrials_.team(full) : full;
  }
  [[nodiscard]] bool teamTrialApplies(int full) const {
    return config_.trialTeams && full > 1 && spheres_.size() < kTeamTrialSpheresPerThread * static_cast<std::size_t>(full);
  }
  static constexpr std::size_t kTeamTrialSpheresPerThread = 2048;
  TeamTrials teamTrials_;  // (solver/parallel/team_trials.hpp: the rounds, the choice, the watch on its rate)
  // a trial at the next batch: the work of a step changed (a wall set moving or stopped: the
  // drums' and cans' segments start so), so the last choice is stale (between batches only)
  void retrialTeams() { teamTrials_.restart(); }
  /// advanceBatch inside the team trials (TeamTrials::begin and end around it, where they apply)
  std::uint64_t advanceBatchTrialled(std::uint64_t maxSteps, double endTime, double nextSample,
                                     const std::atomic<bool>* cancel);

  SimulationConfig config_;
  MaterialTable materials_;
  // the contact law's batch kernels on this CPU, chosen with the tables (finalizeTables): the
  // passes call them a batch at a time, never a law per contact
  void (*pairKernel_)(PairContactBatch&, int, double) = nullptr;
  void (*wallKernel_)(WallContactBatch&, int, double, double) = nullptr;
  std::vector<ClumpTemplate> templates_;
  SphereStore spheres_;
  BodyStore bodies_;
  BondStore bonds_;
  std::vector<Wall> walls_;
  std::function<void(Simulation&)> stepHook_;
  std::function<double(Simulation&)> timedHook_;
  double hookDue_ = std::numeric_limits<double>::infinity();  // s, the timed hook's
  void runTimedHook();  // after a step: the timed hook, if due

  double time_ = 0;
  std::uint64_t stepCount_ = 0;
  std::uint32_t nextPellet_ = 0;
  std::size_t brokenBonds_ = 0;
  std::uint64_t removedBodies_ = 0;
  std::uint64_t rebuilds_ = 0;
  bool prepared_ = false;
  double historyDt_ = 0;  // s, time over which contact and bond history advance in a force pass
  bool forceRebuild_ = true;
  double skin_ = 0;
  double maxRadius_ = 0;
  // periodic boundaries: the period along each periodic axis (0 elsewhere) and the escape box
  // (unbounded along periodic axes)
  bool periodic_ = false;
  Vec3 period_ = Vec3::Zero();
  Vec3 escapeMin_, escapeMax_;

  // broad phase: sparse cell grid (occupied cells only)
  GridGeometry grid_;
  Vec3 gridOrigin_ = Vec3::Constant(1e300);
  // pairs found by each thread in a neighbour search (kept: no allocation per rebuild)
  // (12 bytes, not 32 with the shift itself: the count and fill passes stream these)
  struct FoundPair {
    std::uint32_t i, j;      // i < j
    std::uint8_t cellShift;  // periodic worlds: the shift from i's cell to j's image cell, 2 bits
                             // per axis (1: +period, 2: -period); the spheres' wraps add to it
  };
  // One thread's buffer on cache lines of its own: appends move the vector's end pointer, and
  // two threads' pointers on one line made that line bounce between the cores (two thirds of
  // a chute's pair search)
  template <class T>
  struct alignas(64) ThreadBuffer {
    std::vector<T> items;
  };
  // the rebuild's found pairs: thread t's of fill bucket b at [t * team + b] (rebuildNeighbors)
  std::vector<ThreadBuffer<FoundPair>> foundPairs_;
  static constexpr int kMaxFillBuckets = 64;  // (more threads than this share the buckets)
  std::vector<std::uint32_t> scratchFill_;
  // the wall slots' layout of the previous rebuild, kept as the next one's scratch
  std::vector<std::uint32_t> scratchWallSlotStart_;
  std::vector<WallContact> scratchWallSlots_;
  std::vector<std::uint8_t> scratchWallCount_;
  // the previous rebuild's list arrays, the next rebuild's to fill
  std::vector<std::uint32_t> scratchStart_, scratchJ_;
  std::vector<Vec3> scratchSpring_, scratchShift_;
  std::vector<std::uint8_t> scratchActive_;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> cellEntries_, cellEntriesScratch_;  // (cell key, sphere), scratch
  using PackedSphere = solver::PackedSphere;  // (solver/neighbour/pair_search_kernel.hpp)
  std::vector<PackedSphere> cellSpheres_;  // the cell bins' members in bin order (rebuildNeighbors)
  // One thread's candidates of a cell in the pair search (searchCandidatePairs): its stencil's
  // members (positions and radii), each with its sphere, the code of its cell's shift and
  // (periodic worlds) that shift, m; hits: the scan's scratch. Kept: no allocation per rebuild.
  struct alignas(64) StencilCandidates {
    std::vector<PackedSphere> packed;
    std::vector<Vec3> shift;
    std::vector<std::uint32_t> sphere, hits;
    std::vector<std::uint8_t> code;
    std::uint32_t n = 0;  // entries in use
    void reserve(std::size_t want) {
      if (want <= packed.size()) return;
      const std::size_t size = std::max<std::size_t>(want, 2 * packed.size());
      packed.resize(size);
      shift.resize(size);
      sphere.resize(size);
      hits.resize(size);
      code.resize(size);
    }
  };
  std::vector<StencilCandidates> stencil_;
  std::vector<Vec3> sphereWrap_;  // periodic worlds: the shift of each sphere's image into the domain, at the last rebuild
  struct alignas(64) ThreadSlot {  // one cache line per thread: no false sharing in a batch
    Displacements moved;
    std::uint8_t escaped = 0;  // reduceBody's bits
    double busySeconds = 0;      // force phase 2 (in a batch, with the next drift) of the measured
    std::uint32_t measured = 0;  // steps since the last rebalance (every kBalanceEvery-th step)
    double driftSeconds = 0;     // step()'s drift of the same steps
  };
  static constexpr std::uint32_t kBalanceEvery = 4;
  // The threads' shares of the spheres (threadSplit_.size() - 1 threads; other counts share
  // evenly), moved at each rebuild with the busy times that the batch and step() measured for
  // busyTeam_ threads (force phase 2 of every kBalanceEvery-th step; phase 1 has its own; the
  // batch times phase 2 with the next step's drift of the same bodies: it has no barrier between
  // them); driftSplit_, step()'s drift alone, the same way with step()'s drift times (even until
  // the first rebalance).
  std::vector<double> threadSplit_, driftSplit_;
  int busyTeam_ = 0;
  void rebalanceThreads();
  void startBusyTimings(int nt);  // the slots' timings for nt threads (cleared for another team)
  std::vector<ThreadSlot> batchSlots_;
  std::vector<ThreadBuffer<std::pair<WallId, std::uint32_t>>> foundWalls_;  // wall candidates, the same way
  std::vector<std::uint64_t> sphereCell_;
  // (within a rebuild) each sphere's occupied cell (an index of sphereBins_), and each occupied
  // cell's bin of fixed-wall triangles (an index of staticTriBins_, or kEmpty)
  std::vector<std::uint32_t> sphereBin_, cellStaticBin_;
  KeyedBins<std::uint32_t> sphereBins_;
  KeyedBins<TriangleRef> staticTriBins_;
  std::vector<WallId> movingWalls_;                     // walls with a prescribed motion
  std::vector<KeyedBins<TriangleRef>> movingWallBins_;  // each in its rest frame
  bool staticBinsDirty_ = true;
  std::vector<Vec3> positionAtRebuild_;

  // sphere-sphere contacts: half Verlet list in CSR form + history + per-contact outputs
  std::vector<std::uint32_t> pairStart_, pairJ_;
  // each pair's i (derived from pairStart_ at a rebuild or a load): ownPairForces walks the
  // candidates in one flat loop, without an inner loop per sphere whose exit (after 2-3
  // candidates) is mispredicted at nearly every sphere
  std::vector<std::uint32_t> pairOwner_;
  // owner[k] = i for every entry k of row i of a CSR list (`start`, `entries` in all)
  void fillOwners(const std::vector<std::uint32_t>& start, std::size_t entries, std::vector<std::uint32_t>& owner) const;
  std::vector<Vec3> pairSpring_;
  std::vector<std::uint8_t> pairActive_;
  static constexpr MaterialId kMixedMaterials = 0xffff;
  MaterialId pairMaterial_ = kMixedMaterials;  // every sphere's material at the last rebuild, or kMixedMaterials
  std::vector<Vec3> pairForce_, pairTorqueI_, pairTorqueJ_;
  std::vector<double> pairFn_, pairFt2_;  // |Fn|, |Ft|^2 (the root when reported: forEachPairContact)
  // the tangential force on i, kept only in the steps that record it (recordVectors_): a sample's
  // statistics need it, the step loop does not
  std::vector<Vec3> pairFtVector_;
  bool recordVectors_ = false, recordVectorsAlways_ = false;
  std::uint64_t vectorsStep_ = 0;  // the step whose vectors pairFtVector_ holds (0: none)
  // what a pair's contact needs of its two spheres and bodies, fixed between rebuilds (computed
  // with them, as the contact kernel computed them: the same bits, without three divisions a contact)
  struct PairConstants {
    double effRadius;    // R* = r_i r_j / (r_i + r_j), m
    double effMass;      // m* = m_i m_j / (m_i + m_j), kg
    double rollCapRate;  // (I_i I_j / (I_i + I_j)) / dt, kg m^2 / s: the rolling torque's cap
  };
  // (empty while every pair's are the same: pairShapes_)
  std::vector<PairConstants> pairConst_, scratchConst_;  // (scratch: the rebuild's next lists)
  [[nodiscard]] PairConstants pairConstants(std::uint32_t i, std::uint32_t j) const;
  static PairConstants pairConstantsOf(double ri, double rj, double mi, double mj, double ii, double ij, double dt);
  // Whether every sphere has one radius and every body one mass and one least principal moment
  // (a world of one rigid pellet shape: `simple`, `sphere_equivalent`). Then every pair's
  // constants are the same bits, put in the lanes once instead of read from 24 bytes a touching
  // candidate (an array the size of the lists, streamed from memory in a large world). Noted as
  // spheres are added (a removal or a new order keeps it) and again from a checkpoint.
  enum class PairShapes : std::uint8_t { None, One, Several };
  PairShapes pairShapes_ = PairShapes::None;
  double shapeRadius_ = 0, shapeMass_ = 0, shapeMinInertia_ = 0;  // the one shape's: m, kg, kg m^2
  void notePairShape(double radius, double mass, double minInertia);
  [[nodiscard]] bool pairConstantsUniform() const { return pairShapes_ == PairShapes::One; }
  // periodic worlds only: the image offset of j for each pair (j's position + shift is the image
  // nearest i), fixed between rebuilds because positions are wrapped only at a rebuild
  std::vector<Vec3> pairShift_;
  // periodic worlds: whether pairShift_[k] is not zero (1 byte a pair: the list pass streams
  // these, and reads a shift, 24 bytes, only for the few pairs across a side)
  std::vector<std::uint8_t> pairShifted_;
  void markShiftedPairs();
  std::vector<std::uint32_t> revStart_, revPair_;  // for each j: the pairs k with pairJ_[k] == j
  std::vector<ThreadPairs> threadPairs_;  // per thread, for threadPairsTeam_ threads (0: stale)
  int threadPairsTeam_ = 0;

  // wall contacts
  std::vector<std::uint32_t> wallCandStart_;
  std::vector<std::pair<WallId, std::uint32_t>> wallCand_;
  std::vector<std::uint32_t> wallCandOwner_;  // each candidate's sphere (from wallCandStart_; not saved)
  // wall contacts (this step's and the last step's), CSR by sphere: a sphere has slots only for
  // as many contacts as it has candidate triangles (at most kMaxWallContacts), laid out at each
  // rebuild, so that spheres away from the walls cost no slot (was 6 x 2 x 120 bytes each)
  std::vector<std::uint32_t> wallSlotStart_{0};
  std::vector<WallContact> wallSlots_, wallSlotsPrev_;
  // each wall slot's torques on its sphere, written by wallForces for addWallContacts (the
  // same force pass: not saved)
  struct WallContactTorques {
    Vec3 moment;   ///< (contact point - centre) x force, N m
    Vec3 rolling;  ///< rolling friction, N m
  };
  std::vector<WallContactTorques> wallTorques_;
  std::vector<std::uint8_t> wallCount_, wallCountPrev_;

  // bonds incident to each sphere (CSR over bond indices)
  std::vector<std::uint32_t> sphereBondStart_, sphereBonds_;
  // bond groups (CSR over bond indices, one run of bonds per pellet) and the per-sphere sums of
  // the bond forces and torques (about the sphere centre) that each group writes
  std::vector<std::uint32_t> bondGroupStart_;
  std::vector<std::pair<SphereIndex, SphereIndex>> bondGroupSpheres_;  // [first, last + 1)
  std::vector<Vec3> bondSphereForce_, bondSphereTorque_;
  // per-bond scratch of the force pass (axes and rescale factors of this step), on the stack
  // for a chunk of a group's bonds at a time; len 0: skip
  struct BondGeometry {
    Vec3 axis, axisMid;
    double len, lenMid, shearAlong, bendAlong, shearScale, bendScale;
  };
  static constexpr std::uint32_t kBondChunk = 64;
  bool bondIncidenceDirty_ = true;
  int barrierSpins_ = SpinBarrier::kMaxSpins;  // the batches' barrier spin budget (SpinBarrier)
  std::atomic<bool> escapeFlag_{false};  // set by the force pass when an escape stops the run (escapeStops)
};

}  // namespace pelletdem::solver
